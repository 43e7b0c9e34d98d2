//! `thalweg serve`: the interactive planner in the browser (see `docs/SERVE.md`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use thalweg::serve::{self, Limits, ServeConfig, SourceSpec};

use super::Ctx;

/// Arguments of `thalweg serve`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Sources to plan on, each its own: a DEM file (GeoTIFF, .hgt, .asc, .npz), a folder (the
    /// mosaic of the DEMs in it), a GDAL .vrt, or the URL of a cloud-optimised GeoTIFF
    /// (http(s)://, s3://bucket/key); none: the synthetic demo terrain.
    #[arg(value_name = "SOURCES")]
    pub sources: Vec<PathBuf>,
    /// Serve all SOURCES as one mosaic (as `thalweg plan` reads several files).
    #[arg(long)]
    pub mosaic: bool,
    /// The cache folder and the HTTP timeout.
    #[command(flatten)]
    pub remote: super::common::RemoteArgs,
    /// Address to listen on. The default is loopback only; give e.g. 0.0.0.0:8080 to expose it.
    #[arg(long, default_value = "127.0.0.1:8080", value_name = "ADDR:PORT")]
    pub bind: SocketAddr,
    /// CRS for sources that carry none, e.g. EPSG:21781.
    #[arg(long, value_name = "EPSG:N")]
    pub crs: Option<String>,
    /// Plans run at once (default: the number of cores); more wait in a queue.
    #[arg(long, value_name = "N")]
    pub plan_slots: Option<usize>,
    /// Plans waiting for a slot before the server answers 503.
    #[arg(long, value_name = "N", default_value_t = Limits::default().plan_queue)]
    pub plan_queue: usize,
    /// Time budget of one plan in seconds (requests may ask for less).
    #[arg(long, value_name = "S", default_value_t = Limits::default().max_plan_time_s)]
    pub max_plan_time: f64,
    /// Node-expansion budget of one plan (bounds its memory).
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_expansions)]
    pub max_expansions: usize,
    /// Largest workspace (cells) built for a plan.
    #[arg(long, value_name = "N", default_value_t = Limits::default().max_workspace_cells)]
    pub max_workspace_cells: usize,
    /// Requests per second per client (0: no rate limit).
    #[arg(long, value_name = "N", default_value_t = Limits::default().rate_per_s)]
    pub rate: f64,
    /// Valley detector of every workspace [default: the library default, `curvature`].
    #[arg(long, value_enum)]
    pub valleys: Option<super::valleys::MethodArg>,
    /// The detector's parameters (the same flags as `thalweg valleys`).
    #[command(flatten)]
    pub detector: super::detector::DetectorArgs,
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let defaults = Limits::default();
    let limits = Limits {
        plan_slots: args.plan_slots.unwrap_or(defaults.plan_slots),
        plan_queue: args.plan_queue,
        max_plan_time_s: args.max_plan_time,
        max_expansions: args.max_expansions,
        max_workspace_cells: args.max_workspace_cells,
        rate_per_s: args.rate,
        ..defaults
    };
    if args.mosaic && args.sources.is_empty() {
        anyhow::bail!("--mosaic needs SOURCES: give the files to serve as one mosaic");
    }
    let remote = args.remote.source_options()?;
    let spec = |inputs: Vec<PathBuf>| SourceSpec::Inputs {
        inputs,
        crs: args.crs.clone(),
        remote: remote.clone(),
    };
    let sources = if args.mosaic {
        vec![spec(args.sources.clone())]
    } else {
        args.sources.iter().map(|p| spec(vec![p.clone()])).collect()
    };
    let method = args.valleys.map_or_else(
        thalweg::valley::Method::default,
        super::valleys::MethodArg::method,
    );
    let config = ServeConfig {
        sources,
        bind: args.bind,
        limits,
        valley: args.detector.params(method)?,
    };
    let mut bar = super::progress::Bar::new(ctx.progress);
    serve::run(config, &mut bar, |ready| {
        for s in &ready.sources {
            eprintln!("source {s}");
        }
        if !ready.addr.ip().is_loopback() {
            eprintln!(
                "warning: listening on {} — reachable from other machines",
                ready.addr
            );
        }
        eprintln!(
            "thalweg serve: open http://{}/ (Ctrl-C to stop)",
            ready.addr
        );
    })
    .context("thalweg serve")?;
    eprintln!("thalweg serve: stopped");
    Ok(ExitCode::SUCCESS)
}
