//! Command-line front end: parsing, progress bars, exit codes (0 ok, 1 no route, 2 error).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod common;
mod compare;
mod demo;
mod detector;
mod info;
mod legs;
mod pictures;
mod plan;
pub mod progress;
#[cfg(feature = "serve")]
mod serve;
mod valleys;
mod viewshed;

/// Low, valley-following aircraft routes over real DEMs.
#[derive(Debug, Parser)]
#[command(name = "thalweg", version, about, propagate_version = true)]
struct Cli {
    /// Hide progress bars.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
#[allow(clippy::large_enum_variant)] // parsed once; boxing buys nothing
enum Command {
    /// Describe a DEM file: format, size, CRS, bounds, cell size, elevation range, nodata.
    Info(info::Args),
    /// Run the whole pipeline on the embedded synthetic terrain and write results to a folder.
    Demo(demo::Args),
    /// Detect valleys and write them as GeoJSON, raster and PNG.
    Valleys(valleys::Args),
    /// Plan a route between two lat/lon points.
    Plan(plan::Args),
    /// Run every planner on every start-goal pair of a scenario and write comparison tables.
    Compare(compare::Args),
    /// Serve the interactive planner (map page + JSON API) on the sources given.
    #[cfg(feature = "serve")]
    Serve(serve::Args),
    /// Terrain masking: the lowest altitude at which each cell is seen by the given threats.
    Viewshed(viewshed::Args),
}

/// Shared settings for every command.
#[derive(Debug, Clone, Copy)]
pub struct Ctx {
    /// Show progress bars (stderr is a terminal and `--quiet` is off).
    pub progress: bool,
}

/// Exit code for "ran, but found no route".
pub const EXIT_NO_ROUTE: u8 = 1;
/// Exit code for bad input or any other error.
pub const EXIT_ERROR: u8 = 2;

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_ERROR } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let ctx = Ctx {
        progress: !cli.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let result = match cli.command {
        Command::Info(a) => info::run(a, ctx),
        Command::Demo(a) => demo::run(a, ctx),
        Command::Valleys(a) => valleys::run(a, ctx),
        Command::Plan(a) => plan::run(a, ctx),
        Command::Compare(a) => compare::run(a, ctx),
        #[cfg(feature = "serve")]
        Command::Serve(a) => serve::run(a, ctx),
        Command::Viewshed(a) => viewshed::run(a, ctx),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(EXIT_ERROR)
        }
    }
}
