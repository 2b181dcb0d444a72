//! `jamkit create`.

/// Arguments of `jamkit create`.
#[derive(clap::Args)]
pub struct Args {}

/// Run `jamkit create`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("jamkit create is not built yet")
}
