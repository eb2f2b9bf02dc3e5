//! `gpomcp render` (being built).

#[derive(clap::Args)]
pub struct RenderArgs {}

pub fn run(_args: RenderArgs) -> anyhow::Result<()> {
    anyhow::bail!("`gpomcp render` is not built yet")
}
