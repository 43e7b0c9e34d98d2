//! `thalweg demo`: the whole pipeline on the embedded synthetic terrain (no data files needed).

use std::path::PathBuf;
use std::process::ExitCode;

use thalweg::experiment::demo::run_demo;
use thalweg::terrain::synthetic::SyntheticParams;

use super::Ctx;
use super::progress::Bar;

/// Arguments of `thalweg demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR", default_value = "thalweg-demo")]
    pub out: PathBuf,
    /// Seed of the synthetic terrain (and of the randomised planners).
    #[arg(long, value_name = "N", default_value_t = SyntheticParams::default().seed)]
    pub seed: u64,
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let mut bar = Bar::new(ctx.progress);
    let s = run_demo(&args.out, args.seed, &mut bar)?;
    drop(bar);
    println!(
        "synthetic terrain '{}': {} x {} cells of {} m, {:.0}..{:.0} m; {} valley points",
        s.name,
        s.size[0],
        s.size[1],
        s.cell_size_m,
        s.elevation_m[0],
        s.elevation_m[1],
        s.valley_points
    );
    println!(
        "route from {:.5},{:.5} to {:.5},{:.5} ({:.1} km straight line)\n",
        s.start_goal_latlon[0][0],
        s.start_goal_latlon[0][1],
        s.start_goal_latlon[1][0],
        s.start_goal_latlon[1][1],
        s.distance_m / 1e3
    );
    println!("{}", s.table.to_markdown());
    println!(
        "times: terrain {:.2} s, valleys {:.2} s, planners {:.2} s, pictures+exports {:.2} s, total {:.2} s",
        s.times_s.terrain,
        s.times_s.valleys,
        s.times_s.planning,
        s.times_s.outputs,
        s.times_s.total
    );
    println!("wrote {} files to {}", s.files.len(), args.out.display());
    Ok(ExitCode::SUCCESS)
}
