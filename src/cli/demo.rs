//! `thalweg demo`.

use std::process::ExitCode;

use super::Ctx;

/// Arguments of `thalweg demo`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: Args, _ctx: Ctx) -> anyhow::Result<ExitCode> {
    anyhow::bail!("'thalweg demo' is being built in this change")
}
