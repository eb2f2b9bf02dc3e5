//! `gpomcp eval timing`: per-stage pipeline timings over one scene's tour
//! (docs/results.md, "Time per frame"), at each `--resolution` in turn. For
//! one core: `taskset -c 0 gpomcp eval timing --jobs 1`.

use serde_json::json;

use super::harness::{self, Harness};
use super::output::OutArgs;
use super::tour::{Acc, stage_lines};
use super::{PipelineArgs, Report};

#[derive(clap::Args)]
pub struct TimingArgs {
    /// The scene (built-in name or TOML path).
    #[arg(long, default_value = "hidden_1")]
    pub scene: String,
    /// Camera resolutions WxH, run one after the other.
    #[arg(long, value_delimiter = ',', default_value = "320x240,640x480")]
    pub resolution: Vec<String>,
    /// Seed of the robot and the pipeline.
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
    /// Threads of the pipeline's parallel stages (default: every core); 1, with
    /// `taskset -c 0`, for one core.
    #[arg(long)]
    pub jobs: Option<usize>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub out: OutArgs,
}

/// `WxH` as two positive sizes, else an error naming `--resolution`.
fn parse_resolution(s: &str) -> anyhow::Result<(u32, u32)> {
    let bad = || anyhow::anyhow!("--resolution '{s}': expected WxH, e.g. 320x240");
    let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    anyhow::ensure!(
        (16..=4096).contains(&w) && (16..=4096).contains(&h),
        "--resolution '{s}': width and height must be in 16..=4096"
    );
    Ok((w, h))
}

pub fn run(a: TimingArgs) -> anyhow::Result<()> {
    let sizes: Vec<(u32, u32)> = a
        .resolution
        .iter()
        .map(|s| parse_resolution(s))
        .collect::<anyhow::Result<_>>()?;
    anyhow::ensure!(!sizes.is_empty(), "--resolution names no size");
    let base = crate::settings::load_scene(&a.scene)?;
    let overrides = a.pipeline.resolve()?;
    let pool = super::pool(a.jobs)?;
    let report = Report::create("timing", &a.out)?;
    let bar = super::progress(sizes.len(), "resolutions");
    let mut numbers = Vec::new();
    for (w, h) in sizes {
        let mut scene = base.clone();
        scene.robot.camera.width = w;
        scene.robot.camera.height = h;
        let acc = pool.install(|| -> anyhow::Result<Acc> {
            let mut hs = Harness::new(scene, a.seed, overrides.config(a.seed))?;
            let cmds = harness::full_tour(&hs.scene);
            hs.run(cmds)?;
            Ok(Acc::of_tour(&hs))
        })?;
        let (lines, stages) = stage_lines(
            &format!("{w}x{h}, {} thread(s)", pool.current_num_threads()),
            &acc.stage,
        );
        report.line(lines.join("\n"));
        numbers.push(json!({"width": w, "height": h, "frames": acc.frames, "stage_ms": stages}));
        bar.inc(1);
    }
    bar.finish_and_clear();
    report.finish(&json!({
        "scene": base.name,
        "seed": a.seed,
        "pipeline_overrides": overrides.to_json(),
        "resolutions": numbers,
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_resolution;

    #[test]
    fn resolutions() {
        assert_eq!(parse_resolution("320x240").unwrap(), (320, 240));
        for bad in ["320", "x240", "0x0", "320x240x3", "axb"] {
            let e = parse_resolution(bad).unwrap_err().to_string();
            assert!(e.contains("--resolution"), "{e}");
        }
    }
}
