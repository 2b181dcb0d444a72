//! `jamkit info`.

/// Arguments of `jamkit info`.
#[derive(clap::Args)]
pub struct Args {}

/// Run `jamkit info`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("jamkit info is not built yet")
}
