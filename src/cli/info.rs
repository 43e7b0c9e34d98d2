//! `thalweg info`.

use std::process::ExitCode;

use super::Ctx;

/// Arguments of `thalweg info`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: Args, _ctx: Ctx) -> anyhow::Result<ExitCode> {
    anyhow::bail!("'thalweg info' is being built in this change")
}
