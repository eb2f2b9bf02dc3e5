//! `gpomcp render`: pictures of a scene: a top-down map (with the chosen
//! configuration's frustum), or the head camera's colour or depth image.

use anyhow::Context;
use world::{Config, PoseError, Room, Scene, TopDown, View};

/// `--scale` range (pixels per metre): what [`TopDown`] draws at (it would
/// silently clamp anything else).
pub const SCALE_RANGE: (f32, f32) = (10.0, 1000.0);
/// Most pixels of a top view (8192 x 8192, 200 MB of RGB).
pub const MAX_TOP_PIXELS: u64 = 8192 * 8192;
/// Margin [`TopDown`] draws around the room (m).
const TOP_MARGIN: f32 = 0.3;

/// Refuses a `--scale` that is not a number in [`SCALE_RANGE`], or that
/// would make the top view of `room` larger than [`MAX_TOP_PIXELS`].
pub fn check_scale(scale: f32, room: &Room) -> anyhow::Result<()> {
    let (lo, hi) = SCALE_RANGE;
    anyhow::ensure!(
        scale.is_finite() && (lo..=hi).contains(&scale),
        "--scale must be in [{lo}, {hi}] pixels per metre, got {scale}"
    );
    let side = |len: f32| ((len + 2.0 * TOP_MARGIN) * scale).ceil() as u64;
    let (w, h) = (side(room.max.x - room.min.x), side(room.max.y - room.min.y));
    anyhow::ensure!(
        w * h <= MAX_TOP_PIXELS,
        "--scale {scale} makes a {w} x {h} top view; at most {MAX_TOP_PIXELS} pixels (8192 x 8192): lower --scale"
    );
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ViewKind {
    Top,
    Camera,
    Depth,
    /// The target's reference views as the point-cloud perception gets
    /// them (RGBA PNGs, alpha the matte), written into the folder `-o`:
    /// what `[target] images` can load back, or replace with photographs.
    Reference,
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Built-in scene name or path to a scene TOML file.
    #[arg(long, default_value = "hidden_1")]
    pub scenario: String,
    /// What to draw.
    #[arg(long, value_enum, default_value = "top")]
    pub view: ViewKind,
    /// Waypoint index (default: the scene's start).
    #[arg(long)]
    pub waypoint: Option<usize>,
    /// Lift index (default: the scene's start).
    #[arg(long)]
    pub lift: Option<usize>,
    /// Head preset index (default: the scene's start).
    #[arg(long)]
    pub head: Option<usize>,
    /// Image width for camera/depth (default: the scene's camera).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height for camera/depth.
    #[arg(long)]
    pub height: Option<u32>,
    /// Pixels per metre for the top view.
    #[arg(long, default_value_t = 120.0)]
    pub scale: f32,
    /// Output PNG.
    #[arg(short = 'o', long, default_value = "render.png")]
    pub output: std::path::PathBuf,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let scene = Scene::load(&args.scenario)?;
    if args.view == ViewKind::Top {
        check_scale(args.scale, &scene.room)?;
    }
    let r = &scene.robot;
    let cfg = Config {
        waypoint: args.waypoint.unwrap_or(r.start.waypoint),
        lift: args.lift.unwrap_or(r.start.lift),
        head: args.head.unwrap_or(r.start.head),
    };
    anyhow::ensure!(
        cfg.waypoint < r.waypoints.len(),
        "--waypoint {} out of range (0..{})",
        cfg.waypoint,
        r.waypoints.len()
    );
    anyhow::ensure!(
        cfg.lift < r.lifts.len(),
        "--lift {} out of range (0..{})",
        cfg.lift,
        r.lifts.len()
    );
    anyhow::ensure!(
        cfg.head < r.heads.len(),
        "--head {} out of range (0..{})",
        cfg.head,
        r.heads.len()
    );
    let pose = r
        .camera_pose(&cfg, &PoseError::ZERO)
        .context("configuration")?;
    let (w, h) = (
        args.width.unwrap_or(r.camera.width),
        args.height.unwrap_or(r.camera.height),
    );
    world::limits::camera_size(w, h).map_err(|e| anyhow::anyhow!("--width/--height: {e}"))?;
    let intr = r.intrinsics_at(w, h);
    match args.view {
        ViewKind::Top => {
            let mut td = TopDown::new(&scene, args.scale);
            td.draw_scene(&scene)?;
            td.draw_frustum(&View::new(pose, &intr), [220, 120, 0])?;
            td.save_png(&args.output)?;
        }
        ViewKind::Reference => return write_references(&scene, &args.output),
        ViewKind::Camera | ViewKind::Depth => {
            let present = vec![true; scene.objects.len()];
            let mut rng = <rand_pcg::Pcg64 as rand::SeedableRng>::seed_from_u64(0);
            let frame = world::render(
                &scene,
                &present,
                &pose,
                &intr,
                &world::NoiseModel::default(),
                &mut rng,
            );
            if args.view == ViewKind::Camera {
                world::save_color_png(&frame, &args.output)?;
            } else {
                world::save_depth_png(&frame, &args.output)?;
            }
        }
    }
    println!(
        "wrote {} ({}, waypoint {} lift {} head {})",
        args.output.display(),
        scene.name,
        cfg.waypoint,
        cfg.lift,
        cfg.head
    );
    Ok(())
}

/// `render --view reference`: the reference views into the folder `dir`.
fn write_references(scene: &Scene, dir: &std::path::Path) -> anyhow::Result<()> {
    let views = search::pointcloud::reference_views(scene)
        .with_context(|| format!("reference views of scene '{}'", scene.name))?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (k, v) in views.iter().enumerate() {
        let p = dir.join(format!("reference_{k}.png"));
        v.save_png(&p)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    println!(
        "wrote {} reference views of the target ({} '{}') to {}",
        views.len(),
        scene.target_class,
        scene.target_object().name,
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_must_be_a_drawable_number() {
        let room = Scene::builtin("hidden_1").expect("built-in").room;
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY, 5.0, 1e6] {
            let e = check_scale(bad, &room).expect_err("refused").to_string();
            assert!(
                e.starts_with("--scale must be in [10, 1000] pixels per metre"),
                "{e}"
            );
        }
        assert!(check_scale(120.0, &room).is_ok());
        assert!(check_scale(1000.0, &room).is_ok());
        let big = Room {
            min: nalgebra::Point2::new(0.0, 0.0),
            max: nalgebra::Point2::new(20.0, 20.0),
            height: 2.5,
        };
        let e = check_scale(1000.0, &big).expect_err("too big").to_string();
        assert!(e.contains("at most 67108864 pixels"), "{e}");
    }
}
