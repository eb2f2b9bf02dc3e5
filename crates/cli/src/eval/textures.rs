//! `gpomcp eval textures`: colour similarity of every object's whole texture
//! with the target's studio reference views (the ceiling of the colour
//! prior), per scene; the target is starred.

use serde_json::json;

use super::Report;
use super::output::OutArgs;

#[derive(clap::Args)]
pub struct TexturesArgs {
    /// Scenes (names, groups `hidden`, `objects`, `sweep`, `kinds`, or TOML paths; default every built-in scene).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    #[command(flatten)]
    pub out: OutArgs,
}

pub fn run(a: TexturesArgs) -> anyhow::Result<()> {
    let scenes = super::load_scenes_or_builtin(&a.scenes)?;
    let report = Report::create("textures", &a.out)?;
    let mut numbers = Vec::new();
    for scene in &scenes {
        let refs = world::render::render_target_reference(scene, 6, 160, 120)
            .into_iter()
            .map(|f| {
                Ok(perception::ReferenceView {
                    mask: Some(f.depth.iter().map(|&d| d > 0.0).collect()),
                    image: perception::RgbImage::new(
                        f.intrinsics.width,
                        f.intrinsics.height,
                        f.color,
                    )?,
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let rh = perception::ColorHistogram::from_views(&refs);
        let mut objects = Vec::new();
        let sims: Vec<String> = scene
            .objects
            .iter()
            .map(|o| {
                let t = world::render::Texture::procedural(o.texture_seed);
                let s = perception::ColorHistogram::from_colors(&t.texels).similarity(&rh);
                objects.push(json!({"object": o.name, "target": o.is_target, "similarity": s}));
                format!("{}{}:{:.2}", o.name, if o.is_target { "*" } else { "" }, s)
            })
            .collect();
        report.line(format!("{}: {}", scene.name, sims.join(" ")));
        numbers.push(json!({"scene": scene.name, "objects": objects}));
    }
    report.finish(&json!({ "scenes": numbers }))?;
    Ok(())
}
