//! `gpomcp render`: pictures of a scene: a top-down map (with the chosen
//! configuration's frustum), or the head camera's colour or depth image.

use anyhow::Context;
use world::{Config, PoseError, Scene, TopDown, View};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ViewKind {
    Top,
    Camera,
    Depth,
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
    anyhow::ensure!(
        (1..=4096).contains(&w) && (1..=4096).contains(&h),
        "image size must be 1..=4096"
    );
    let intr = r.intrinsics_at(w, h);
    match args.view {
        ViewKind::Top => {
            let mut td = TopDown::new(&scene, args.scale);
            td.draw_scene(&scene)?;
            td.draw_frustum(&View::new(pose, &intr), [220, 120, 0])?;
            td.save_png(&args.output)?;
        }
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
