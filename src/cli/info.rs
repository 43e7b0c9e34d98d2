//! `thalweg info`: describe a DEM (format, size, sample type, CRS and where it came from,
//! pixel convention, bounds native and lon/lat, cell size in metres, elevation statistics,
//! nodata) as text or JSON. Takes the sources `thalweg plan` takes: one file, several files
//! (their mosaic), a folder, a GDAL VRT or a COG URL; anything but one plain file is described
//! as the virtual raster [`thalweg::source::Source`] makes of it, with its members.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use serde::Serialize;
use thalweg::dem::{self, CrsSource, DemFormat, OpenOptions, Summary};
use thalweg::grid::{Crs, PixelIs};

use super::Ctx;

/// Arguments of `thalweg info`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// DEM: a file (GeoTIFF, SRTM .hgt, ESRI ASCII grid .asc, .npz), several files (their
    /// mosaic), a folder, a GDAL .vrt, or the URL of a COG (http(s)://, s3://bucket/key).
    #[arg(required = true, value_name = "DEM")]
    pub file: Vec<PathBuf>,
    /// CRS for a raster that carries none (or to override a wrong one), e.g. EPSG:21781.
    #[arg(long, value_name = "EPSG:N")]
    pub crs: Option<String>,
    /// Vertical unit of the values, overriding what the file states (m, ft, us-ft).
    #[arg(long, value_enum, value_name = "UNIT")]
    pub z_unit: Option<super::common::ZUnitArg>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// The cache folder and the HTTP timeout.
    #[command(flatten)]
    pub remote: super::common::RemoteArgs,
}

/// The members of a source that is not one plain file.
#[derive(Debug, Serialize)]
struct Members {
    /// `mosaic` (several files or a folder), `vrt` or `cog`.
    kind: &'static str,
    /// The files (or the URL).
    members: Vec<String>,
}

/// The JSON document printed by `thalweg info --json`.
#[derive(Debug, Serialize)]
struct Report {
    file: String,
    format: DemFormat,
    sample_type: String,
    crs: Option<String>,
    crs_geographic: Option<bool>,
    crs_source: CrsSource,
    pixel_is: PixelIs,
    geotransform: [f64; 6],
    nodata_value: Option<f64>,
    vertical: thalweg::dem::Vertical,
    #[serde(flatten)]
    source: Option<Members>,
    #[serde(flatten)]
    summary: Summary,
}

/// One plain file (not several, a folder, a VRT or a URL): read by the file reader alone.
fn single_file(inputs: &[PathBuf]) -> bool {
    matches!(inputs, [one] if !one.is_dir()
        && !thalweg::source::is_url(one)
        && !one.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("vrt")))
}

fn fmt_bounds(b: (f64, f64, f64, f64), geographic: bool) -> String {
    let p = if geographic { 6 } else { 3 };
    format!(
        "x {:.p$} .. {:.p$}, y {:.p$} .. {:.p$}",
        b.0,
        b.2,
        b.1,
        b.3,
        p = p
    )
}

/// Runs the command.
pub fn run(args: Args, _ctx: Ctx) -> anyhow::Result<ExitCode> {
    let label = match args.file.as_slice() {
        [one] => one.display().to_string(),
        [first, rest @ ..] => format!("{} (+{} files)", first.display(), rest.len()),
        [] => anyhow::bail!("no DEM given"),
    };
    let crs = args
        .crs
        .as_deref()
        .map(Crs::parse)
        .transpose()
        .with_context(|| format!("{label}: --crs"))?;
    let user_crs = crs.is_some();
    let options = OpenOptions {
        crs,
        z_unit: args.z_unit.map(Into::into),
    };
    let (dem, source, vertical, members) = if single_file(&args.file) {
        let (dem, source, vertical) = dem::open_full(&args.file[0], &options)?;
        (dem, source, vertical, None)
    } else {
        let remote = args.remote.source_options()?;
        let src = thalweg::source::Source::open_with(&args.file, &options, &remote)?;
        let dem = src.read_all()?;
        let kind = match args.file.as_slice() {
            [one] if thalweg::source::is_url(one) => "cog",
            [one] if !one.is_dir() => "vrt",
            _ => "mosaic",
        };
        let members = Members {
            kind,
            members: src
                .members()
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
        };
        // What the members state (a mosaic's first member for the datum); a source converts
        // every member to metres.
        let vertical = src.vertical().cloned().unwrap_or(thalweg::dem::Vertical {
            unit: thalweg::dem::ZUnit::Metre,
            source: match options.z_unit {
                Some(_) => thalweg::dem::UnitSource::User,
                None => thalweg::dem::UnitSource::File {
                    what: "each member's own unit, converted to metres".into(),
                },
            },
            declared: None,
            datum: src.vertical_datum().map(str::to_string),
        });
        let crs_source = if user_crs {
            CrsSource::User
        } else {
            CrsSource::File
        };
        (dem, crs_source, vertical, Some(members))
    };
    let summary = dem.summary()?;
    let geographic = dem.crs.as_ref().map(Crs::is_geographic);
    let report = Report {
        file: label,
        format: dem.format,
        sample_type: dem.sample_type.clone(),
        crs: dem.crs.as_ref().map(|c| c.to_string()),
        crs_geographic: geographic,
        crs_source: source,
        pixel_is: dem.pixel_is,
        geotransform: dem.transform.0,
        nodata_value: dem.nodata.filter(|v| v.is_finite()),
        vertical,
        source: members,
        summary,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    let s = &report.summary;
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("{k:<15}{v}\n"));
    line("file", report.file.clone());
    if let Some(m) = &report.source {
        line(
            "source",
            format!(
                "{} of {} member(s), read as one virtual raster",
                m.kind,
                m.members.len()
            ),
        );
        for p in m.members.iter().take(20) {
            line("  member", p.clone());
        }
        if m.members.len() > 20 {
            line("  member", format!("… and {} more", m.members.len() - 20));
        }
    }
    line("format", format!("{:?}", report.format));
    line("sample type", report.sample_type.clone());
    line(
        "size",
        format!(
            "{} x {} cells ({} cols x {} rows)",
            s.width, s.height, s.width, s.height
        ),
    );
    let crs_text = match (&report.crs, &report.crs_source) {
        (Some(c), CrsSource::File) => format!("{c} (from the file)"),
        (Some(c), CrsSource::User) => format!("{c} (given with --crs)"),
        (Some(c), CrsSource::Assumed { reason }) => format!("{c} (ASSUMED: {reason})"),
        (None, _) => "none".into(),
    };
    line("crs", crs_text);
    let v = &report.vertical;
    line(
        "z unit",
        match &v.source {
            thalweg::dem::UnitSource::File { what } => {
                format!("{} (from the file: {what}); values shown in metres", v.unit)
            }
            thalweg::dem::UnitSource::User => {
                format!("{} (given with --z-unit); values shown in metres", v.unit)
            }
            thalweg::dem::UnitSource::Assumed { reason } => {
                format!("metre (ASSUMED: {reason}; name it with --z-unit m|ft|us-ft)")
            }
        },
    );
    line(
        "vertical datum",
        v.datum
            .clone()
            .unwrap_or_else(|| "not stated by the file (heights taken as MSL)".into()),
    );
    line(
        "pixel is",
        match report.pixel_is {
            PixelIs::Area => "area (values are cell means; bounds are cell edges)".into(),
            PixelIs::Point => {
                "point (values are samples; bounds are half a cell beyond the outer samples)".into()
            }
        },
    );
    let geo = geographic.unwrap_or(false);
    line("bounds", fmt_bounds(s.bounds, geo));
    if let Some(b) = s.bounds_lonlat_deg {
        line(
            "bounds lonlat",
            format!("lon {:.6} .. {:.6}, lat {:.6} .. {:.6}", b.0, b.2, b.1, b.3),
        );
    }
    line(
        "pixel size",
        format!(
            "{} x {} {}",
            s.pixel_size.0,
            s.pixel_size.1,
            if geo { "deg" } else { "CRS units" }
        ),
    );
    if let Some((ew, ns)) = s.cell_size_m {
        line(
            "cell size",
            format!(
                "{ew:.2} m E-W x {ns:.2} m N-S{}",
                if geo { " (at the centre)" } else { "" }
            ),
        );
    }
    if let (Some(lo), Some(hi), Some(mean)) = (s.min_m, s.max_m, s.mean_m) {
        line(
            "elevation",
            format!("min {lo} m, max {hi} m, mean {mean:.2} m"),
        );
    }
    line(
        "nodata value",
        match dem.nodata {
            Some(v) => format!("{v}"),
            None => "none declared".into(),
        },
    );
    let total = (s.width * s.height) as f64;
    line(
        "nodata cells",
        format!(
            "{} ({:.3} %)",
            s.nodata_cells,
            100.0 * s.nodata_cells as f64 / total.max(1.0)
        ),
    );
    if s.implausible_cells > 0 {
        line(
            "implausible",
            format!(
                "{} cells outside -500..9000 m or non-finite, taken as nodata (an undeclared \
                 nodata value?)",
                s.implausible_cells
            ),
        );
    }
    print!("{out}");
    Ok(ExitCode::SUCCESS)
}
