//! The report folder of `gpomcp run`: `episode.json` (config and log, rewritten
//! after every step so an interrupted or failed episode keeps what it did),
//! one top-down picture per step and `index.html` showing them in order.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use nalgebra::{Point3, Vector3};
use search::episode::{EpisodeConfig, EpisodeLog, StepLog, StepView};
use search::state::Target;
use serde::Serialize;
use world::{OBox, Scene, TopDown, View};

use crate::lines::{step_line, top_beliefs};
use crate::settings::PerceptionKind;

/// What `episode.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeReport {
    /// `running` while the episode goes on, then `finished` or `error`.
    pub status: String,
    /// The `--scenario` argument as given.
    pub scenario: String,
    pub scene: String,
    pub scene_origin: String,
    pub perception: String,
    pub config: EpisodeConfig,
    /// The episode's log; `None` only when it failed before its first step.
    pub log: Option<EpisodeLog>,
    pub error: Option<String>,
    /// Picture file per step (relative to the folder), `None` where none was drawn.
    pub pictures: Vec<Option<String>>,
    pub warnings: Vec<String>,
    /// Files of the final report that could not be written, with the cause
    /// (not part of `episode.json`: it is what `episode.json` may lack).
    #[serde(skip)]
    pub not_written: Vec<String>,
}

pub struct ReportWriter {
    dir: PathBuf,
    pictures_on: bool,
    px_per_m: f32,
    report: EpisodeReport,
    steps: Vec<StepLog>,
    target_known: Vec<Option<usize>>,
}

impl ReportWriter {
    /// Creates the folder and writes a first `episode.json` (status `running`).
    pub fn create(
        dir: &Path,
        scene: &Scene,
        scenario: &str,
        cfg: &EpisodeConfig,
        perception: PerceptionKind,
        pictures: bool,
    ) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the report folder {}", dir.display()))?;
        let width = (scene.room.max.x - scene.room.min.x + 0.6).max(0.1);
        let w = Self {
            dir: dir.to_path_buf(),
            pictures_on: pictures,
            px_per_m: (1000.0 / width).clamp(40.0, 250.0),
            report: EpisodeReport {
                status: "running".into(),
                scenario: scenario.into(),
                scene: scene.name.clone(),
                scene_origin: scene.origin.clone(),
                perception: perception.name().into(),
                config: cfg.clone(),
                log: None,
                error: None,
                pictures: Vec::new(),
                warnings: Vec::new(),
                not_written: Vec::new(),
            },
            steps: Vec::new(),
            target_known: Vec::new(),
        };
        w.write_json()?;
        Ok(w)
    }

    fn json_path(&self) -> PathBuf {
        self.dir.join("episode.json")
    }

    /// Writes `episode.json` atomically, so a reader (or a full disk) never
    /// leaves half of it: the previous complete version stays until the new
    /// one is whole.
    fn write_json(&self) -> anyhow::Result<()> {
        let text =
            serde_json::to_string_pretty(&self.snapshot()).context("serialising the episode")?;
        crate::atomic::write(&self.json_path(), text.as_bytes())
    }

    /// The report as it stands, with the steps so far as its log while none came back.
    fn snapshot(&self) -> EpisodeReport {
        let mut r = self.report.clone();
        if r.log.is_none() && !self.steps.is_empty() {
            r.log = Some(self.partial_log());
        }
        r
    }

    /// Writes `index.html` atomically (also while the episode runs, so an
    /// interrupted run can be looked at).
    fn write_index(&self) -> anyhow::Result<()> {
        crate::atomic::write(&self.dir.join("index.html"), self.index_html().as_bytes())
    }

    /// The log of the steps seen so far, for an episode that never returned one.
    fn partial_log(&self) -> EpisodeLog {
        let gamma = self.report.config.params.gamma;
        let (ret, _) = self
            .steps
            .iter()
            .fold((0.0, 1.0), |(r, d), s| (r + d * s.reward, d * gamma));
        EpisodeLog {
            scene: self.report.scene.clone(),
            planner: self.report.config.planner.name().into(),
            perception: self.report.perception.clone(),
            seed: self.report.config.seed,
            steps: self.steps.clone(),
            discounted_return: ret,
            n_steps: self.steps.len() as u32,
            success: false,
            declared: None,
            error: self
                .report
                .error
                .clone()
                .or_else(|| Some("episode did not finish".into())),
            objects_detected: 0,
        }
    }

    /// Records one step: its log, its picture, and a fresh `episode.json`. Never fails:
    /// problems become warnings so that the episode goes on.
    pub fn step(&mut self, view: &StepView) {
        self.steps.push(view.log.clone());
        let mut pic = None;
        if self.pictures_on {
            let name = format!("step_{:03}.png", view.log.step);
            // Through a temporary file: a failed picture leaves no truncated PNG.
            let drawn = crate::atomic::write_with(&self.dir.join(&name), |tmp| {
                draw_step(view, &self.report.config, self.px_per_m, tmp)
            });
            match drawn {
                Ok(()) => pic = Some(name),
                Err(e) => self
                    .report
                    .warnings
                    .push(format!("step {}: picture not drawn: {e:#}", view.log.step)),
            }
        }
        self.report.pictures.push(pic);
        self.target_known.push(target_known_index(view));
        if let Err(e) = self.write_json().and_then(|_| self.write_index()) {
            self.report
                .warnings
                .push(format!("step {}: {e:#}", view.log.step));
        }
    }

    /// Writes the final `episode.json` and `index.html`. `Err` of the episode
    /// is its error text. A file that cannot be written does not stop the
    /// others: each failure is listed in [`EpisodeReport::not_written`] (the
    /// previous version of that file, if any, is kept), so the caller can
    /// still print the result and say what is missing.
    pub fn finish(mut self, result: Result<EpisodeLog, String>) -> EpisodeReport {
        match result {
            Ok(log) => {
                self.report.status = if log.error.is_some() {
                    "error".into()
                } else {
                    "finished".into()
                };
                self.report.error = log.error.clone();
                self.report.log = Some(log);
            }
            Err(e) => {
                self.report.status = "error".into();
                self.report.error = Some(e);
                if !self.steps.is_empty() {
                    self.report.log = Some(self.partial_log());
                }
            }
        }
        // The episode is the valuable part: write it before anything else.
        let failures: Vec<String> = [self.write_json(), self.write_index()]
            .into_iter()
            .filter_map(|r| r.err().map(|e| format!("{e:#}")))
            .collect();
        self.report.not_written = failures;
        self.report
    }

    fn index_html(&self) -> String {
        let snap = self.snapshot();
        let r = &snap;
        let mut h = String::new();
        let title = format!(
            "{} / {} / seed {}",
            r.scene,
            r.config.planner.name(),
            r.config.seed
        );
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
             body{{font-family:sans-serif;margin:1em 2em;max-width:1400px}} pre{{background:#f4f4f4;padding:.5em;overflow-x:auto}}\
             table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:2px 6px;text-align:left;vertical-align:top}}\
             section{{border-top:2px solid #888;margin-top:1.5em;padding-top:.5em}} img{{max-width:100%;border:1px solid #ccc}}\
             .ok{{color:#080}} .bad{{color:#b00}}</style></head><body>\n<h1>{t}</h1>\n",
            t = esc(&title)
        );
        let _ = writeln!(
            h,
            "<p>scenario <code>{}</code> ({}), perception {}, status <b>{}</b></p>",
            esc(&r.scenario),
            esc(&r.scene_origin),
            esc(&r.perception),
            esc(&r.status)
        );
        match &r.log {
            Some(log) => {
                let _ = writeln!(
                    h,
                    "<p class=\"{}\"><b>{}</b>: discounted return {:.1}, {} steps, declared {}, {} objects detected</p>",
                    if log.success { "ok" } else { "bad" },
                    if log.success { "success" } else { "failure" },
                    log.discounted_return,
                    log.n_steps,
                    log.declared
                        .map_or("nothing".to_string(), |i| format!("object_{i}")),
                    log.objects_detected
                );
            }
            None => h.push_str("<p class=\"bad\">No step was taken.</p>\n"),
        }
        if let Some(e) = &r.error {
            let _ = writeln!(h, "<p class=\"bad\">error: {}</p>", esc(e));
        }
        for w in &r.warnings {
            let _ = writeln!(h, "<p>warning: {}</p>", esc(w));
        }
        let cfg = serde_json::to_string_pretty(&r.config).unwrap_or_default();
        let _ = writeln!(
            h,
            "<details><summary>configuration</summary><pre>{}</pre></details>",
            esc(&cfg)
        );
        h.push_str("<p>Pictures: top-down room; detected objects coloured by their share of the belief of being the target (blue 0 to red 1); guess-grid probability as a heat map (normalised to its maximum); the true target ringed in red; the robot at its waypoint with the camera frustum in orange. Raw data: <a href=\"episode.json\">episode.json</a>.</p>\n");
        let steps = r.log.as_ref().map(|l| l.steps.as_slice()).unwrap_or(&[]);
        if !steps.is_empty() {
            h.push_str("<h2>Steps</h2>\n<table><tr><th>step</th><th>action</th><th>reward</th><th>seen</th><th>top hypothesis</th><th>planning ms</th><th>sims</th><th>nodes</th></tr>\n");
            for s in steps {
                let top = top_beliefs(s, 1)
                    .first()
                    .map(|(n, p)| format!("{n} {p:.2}"))
                    .unwrap_or_default();
                let seen: Vec<String> = s
                    .seen
                    .iter()
                    .map(|o| format!("o{}{}", o.id, if o.new { "*" } else { "" }))
                    .collect();
                let _ = writeln!(
                    h,
                    "<tr><td><a href=\"#step{n}\">{n}</a></td><td>{}</td><td>{:.0}</td><td>{}</td><td>{}</td><td>{:.1}</td><td>{}</td><td>{}</td></tr>",
                    esc(&s.action),
                    s.reward,
                    esc(&seen.join(" ")),
                    esc(&top),
                    s.planning_ms,
                    s.sims,
                    s.tree_nodes,
                    n = s.step
                );
            }
            h.push_str("</table>\n<p>(* = newly detected)</p>\n");
        }
        for (i, s) in steps.iter().enumerate() {
            let _ = writeln!(
                h,
                "<section id=\"step{}\"><h2>Step {}: {}</h2>",
                s.step,
                s.step,
                esc(&s.action)
            );
            if let Some(Some(p)) = r.pictures.get(i) {
                let _ = writeln!(
                    h,
                    "<img src=\"{}\" alt=\"step {}\" loading=\"lazy\">",
                    esc(p),
                    s.step
                );
            }
            h.push_str("<table>\n");
            let row = |h: &mut String, k: &str, v: String| {
                let _ = writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
            };
            row(&mut h, "reward", format!("{:.1}", s.reward));
            if let Some(ok) = s.removed {
                row(&mut h, "removed", ok.to_string());
            }
            let seen: Vec<String> = s
                .seen
                .iter()
                .map(|o| {
                    format!(
                        "o{} score {:.2}, {} cells{}",
                        o.id,
                        o.score,
                        o.seen_cells.count_ones(),
                        if o.new { ", new" } else { "" }
                    )
                })
                .collect();
            row(
                &mut h,
                "seen",
                if seen.is_empty() {
                    "nothing".into()
                } else {
                    seen.join("; ")
                },
            );
            let bel: Vec<String> = top_beliefs(s, 5)
                .iter()
                .map(|(n, p)| format!("{n} {p:.3}"))
                .collect();
            row(&mut h, "belief (top 5)", bel.join(", "));
            if let Some(Some(t)) = self.target_known.get(i) {
                row(&mut h, "true target", format!("object_{t}"));
            }
            row(
                &mut h,
                "planning",
                format!(
                    "{:.1} ms, {} sims ({} replayed), {} tree nodes, best root value {:.1}",
                    s.planning_ms, s.sims, s.replayed, s.tree_nodes, s.root_value
                ),
            );
            row(
                &mut h,
                "filter",
                format!(
                    "{}, {} particles reinvigorated",
                    if s.reused_branch {
                        "tree re-rooted on the real branch"
                    } else {
                        "fresh tree"
                    },
                    s.reinvigorated
                ),
            );
            if let (Some(ms), Some(n)) = (s.grow_ms, s.grow_replayed) {
                row(
                    &mut h,
                    "tree grown",
                    format!(
                        "{n} histories replayed in {ms:.1} ms, {:.2} observed differently",
                        s.grow_differs.unwrap_or(0.0)
                    ),
                );
            }
            row(&mut h, "line", step_line(s));
            h.push_str("</table></section>\n");
        }
        h.push_str("</body></html>\n");
        h
    }
}

/// Which known object (if any) is the true target, by the simulator's matching rule.
fn target_known_index(view: &StepView) -> Option<usize> {
    let t = view.scene.objects.get(view.scene.target)?;
    view.known
        .objects
        .iter()
        .enumerate()
        .filter(|(_, k)| (k.obox.center - t.obox.center).norm() < 0.15)
        .min_by(|a, b| {
            (a.1.obox.center - t.obox.center)
                .norm()
                .total_cmp(&(b.1.obox.center - t.obox.center).norm())
        })
        .map(|(i, _)| i)
}

/// HTML-escapes text.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// Blue (0) to red (1).
fn share_color(p: f32) -> [u8; 3] {
    let t = p.clamp(0.0, 1.0);
    let lerp = |a: f32, b: f32| (a + (b - a) * t).round() as u8;
    [lerp(40.0, 230.0), lerp(90.0, 30.0), lerp(230.0, 30.0)]
}

/// One step's top-down picture.
pub fn draw_step(
    view: &StepView,
    cfg: &EpisodeConfig,
    px_per_m: f32,
    path: &Path,
) -> anyhow::Result<()> {
    let scene = view.scene;
    let mut td = TopDown::new(scene, px_per_m);
    td.draw_scene(scene)?;
    // Guess grid: stacked surfaces share a column, so sum per (x, y) bin, then
    // normalise to the largest column for display.
    let res = cfg.grid_resolution.max(0.005);
    let mut bins: rustc_hash::FxHashMap<(i32, i32), f64> = Default::default();
    for (c, cell) in view.grid.grid.cells.iter().enumerate() {
        let p = view.grid.probability(c);
        if p > 0.0 && p.is_finite() {
            *bins
                .entry((
                    (cell.center.x / res).round() as i32,
                    (cell.center.y / res).round() as i32,
                ))
                .or_default() += p;
        }
    }
    let max = bins.values().copied().fold(0.0f64, f64::max);
    if max > 0.0 {
        let mut heat: Vec<(Point3<f32>, f32)> = bins
            .iter()
            .map(|(&(ix, iy), &p)| {
                (
                    Point3::new(ix as f32 * res, iy as f32 * res, 0.0),
                    (p / max) as f32,
                )
            })
            .collect();
        heat.sort_by(|a, b| a.1.total_cmp(&b.1));
        td.draw_heat(&heat, res)?;
    }
    // Detected objects by their belief share of being the target.
    for (i, k) in view.known.objects.iter().enumerate() {
        let share = view.belief.target_share(Target::Object(i as u8));
        let (rgb, label) = if k.removed {
            ([170, 170, 170], format!("o{i} removed"))
        } else if k.obstacle {
            ([120, 120, 160], format!("o{i} {share:.2} obst."))
        } else {
            (share_color(share), format!("o{i} {share:.2}"))
        };
        td.draw_box(&k.obox, rgb, Some(&label))?;
    }
    // The true target, named.
    if let Some(t) = scene.objects.get(scene.target) {
        td.draw_text(
            t.obox.center.x - t.obox.half.x,
            t.obox.center.y - t.obox.half.y.max(t.obox.half.x) - 0.05,
            "TARGET",
            (0.12 * px_per_m as f64).max(10.0),
        )?;
    }
    // Robot (a 0.35 m square at its waypoint) and camera.
    let conf = view.frame.conf;
    if let Some(w) = scene.robot.waypoints.get(conf.waypoint as usize) {
        td.draw_box(
            &OBox::new(
                Point3::new(w.x, w.y, 0.5),
                w.yaw,
                Vector3::new(0.35, 0.35, 1.0),
            ),
            [60, 60, 60],
            Some("robot"),
        )?;
    }
    let pose = view
        .frame
        .truth
        .as_ref()
        .map(|t| t.camera_pose)
        .unwrap_or(view.frame.believed_camera);
    td.draw_frustum(&View::new(pose, &scene.robot.intrinsics()), [230, 130, 0])?;
    let fs = (0.1 * px_per_m as f64).clamp(10.0, 20.0);
    let line1 = format!(
        "step {}  {}  r={:.0}  (waypoint {}, lift {}, head {})",
        view.log.step, view.log.action, view.log.reward, conf.waypoint, conf.lift, conf.head
    );
    let line2 = format!(
        "target share: {}",
        top_beliefs(view.log, 4)
            .iter()
            .map(|(n, p)| format!("{n} {p:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    td.draw_text(scene.room.min.x - 0.25, scene.room.max.y + 0.28, &line1, fs)?;
    td.draw_text(
        scene.room.min.x - 0.25,
        scene.room.max.y + 0.28 - 1.2 * fs as f32 / px_per_m,
        &line2,
        fs,
    )?;
    td.save_png(path)?;
    Ok(())
}
