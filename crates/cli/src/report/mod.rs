//! The report folder of `gpomcp run`: `episode.json` (config and log, rewritten
//! after every step so an interrupted or failed episode keeps what it did),
//! one top-down picture per step and `index.html` showing them in order.

use std::path::{Path, PathBuf};

use anyhow::Context;
use search::episode::{EpisodeConfig, EpisodeLog, StepLog, StepView};
use serde::Serialize;
use world::Scene;

use crate::settings::PerceptionKind;

mod html;
mod picture;
pub use picture::draw_step;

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
    /// The point-cloud pipeline's overrides (`--pipeline-config`), when any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<serde_json::Value>,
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
        pipeline: Option<serde_json::Value>,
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
                pipeline,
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
        crate::atomic::write(
            &self.dir.join("index.html"),
            html::index(&self.snapshot(), &self.target_known).as_bytes(),
        )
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
