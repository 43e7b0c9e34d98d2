//! Arguments and loading shared by the commands that work on a DEM.

use std::path::PathBuf;

use anyhow::{Context, bail};
use thalweg::dem::{self, OpenOptions};
use thalweg::grid::Crs;
use thalweg::progress::Progress;
use thalweg::source::Source;
use thalweg::terrain::{Crop, NodataPolicy, Terrain, TerrainParams};

/// Vertical units on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ZUnitArg {
    /// Metres.
    M,
    /// International feet (0.3048 m).
    Ft,
    /// US survey feet (1200/3937 m).
    UsFt,
}

impl From<ZUnitArg> for dem::ZUnit {
    fn from(u: ZUnitArg) -> Self {
        match u {
            ZUnitArg::M => dem::ZUnit::Metre,
            ZUnitArg::Ft => dem::ZUnit::Foot,
            ZUnitArg::UsFt => dem::ZUnit::UsSurveyFoot,
        }
    }
}

/// Which DEM, in which CRS, cropped how, at what cell size.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkspaceArgs {
    /// DEM: a file (GeoTIFF, SRTM .hgt, ESRI ASCII grid .asc, .npz), several files, a folder
    /// of them, or a GDAL VRT mosaic (.vrt); several are mosaicked into one source.
    #[arg(required = true, num_args = 1..)]
    pub dem: Vec<PathBuf>,
    /// CRS for a raster that carries none, e.g. EPSG:21781.
    #[arg(long, value_name = "EPSG:N")]
    pub crs: Option<String>,
    /// Vertical unit of the DEM's values, overriding what the file states (GDAL band unit,
    /// GeoTIFF VerticalUnits key, .prj VERT_CS unit); values are converted to metres.
    #[arg(long, value_enum, value_name = "UNIT")]
    pub z_unit: Option<ZUnitArg>,
    /// Workspace cell size in metres (default: close to the native spacing).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub cell_size: Option<f64>,
    /// Crop to a lat/lon box: south,west,north,east in degrees.
    #[arg(
        long,
        value_name = "S,W,N,E",
        allow_hyphen_values = true,
        conflicts_with = "center"
    )]
    pub bbox: Option<String>,
    /// Crop to a square around a point: lat,lon in degrees (with --radius-km).
    #[arg(
        long,
        value_name = "LAT,LON",
        allow_hyphen_values = true,
        requires = "radius_km"
    )]
    pub center: Option<String>,
    /// Half the side of the --center square, in kilometres.
    #[arg(
        long,
        value_name = "KM",
        requires = "center",
        allow_negative_numbers = true
    )]
    pub radius_km: Option<f64>,
    /// The cache folder and the HTTP timeout.
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Nodata voids of at most this many cells are filled; larger ones are no-fly.
    #[arg(long, value_name = "N", default_value_t = NodataPolicy::default().max_fill_cells)]
    pub max_fill_cells: usize,
}

/// The cache folder and HTTP timeout of every command that reads DEMs (`plan`, `info`,
/// `serve`, …).
#[derive(Debug, Clone, clap::Args)]
pub struct RemoteArgs {
    /// Cache folder (fetched COG tiles, preprocessed workspaces, masking fields); default the
    /// platform cache folder (e.g. ~/.cache/thalweg).
    #[arg(long, value_name = "DIR", conflicts_with = "no_cache")]
    pub cache: Option<PathBuf>,
    /// Use no cache folder (remote tiles are kept in memory only).
    #[arg(long)]
    pub no_cache: bool,
    /// Timeout of each HTTP request for a remote DEM (s).
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub http_timeout: f64,
}

impl RemoteArgs {
    /// The cache folder: `--cache`, else the platform's, none with `--no-cache`.
    pub fn cache_dir(&self) -> Option<PathBuf> {
        if self.no_cache {
            return None;
        }
        self.cache
            .clone()
            .or_else(thalweg::source::default_cache_dir)
    }

    /// The remote-source options, after checking the timeout.
    pub fn source_options(&self) -> anyhow::Result<thalweg::source::SourceOptions> {
        if !(self.http_timeout.is_finite() && self.http_timeout > 0.0) {
            bail!(
                "--http-timeout must be a positive number of seconds, got {}",
                self.http_timeout
            );
        }
        Ok(thalweg::source::SourceOptions {
            cache_dir: self.cache_dir(),
            http_timeout_s: self.http_timeout,
        })
    }
}

/// Largest `--cell-size` accepted (m).
const MAX_CELL_SIZE_M: f64 = 10_000.0;

/// Parses `a,b,c,...` into exactly `n` finite numbers.
fn numbers(flag: &str, s: &str, n: usize) -> anyhow::Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{flag} '{s}': expected {n} comma-separated numbers"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("{flag} '{s}': expected {n} comma-separated finite numbers");
    }
    Ok(v)
}

impl WorkspaceArgs {
    /// The DEM as named in messages (the first input, or the folder).
    pub fn dem_label(&self) -> String {
        match self.dem.as_slice() {
            [one] => one.display().to_string(),
            [first, rest @ ..] => format!("{} (+{} files)", first.display(), rest.len()),
            [] => String::new(),
        }
    }

    /// One plain file (not a folder, several files, a VRT or a URL): read by the file reader
    /// alone.
    fn single_file(&self) -> bool {
        matches!(self.dem.as_slice(), [one] if !one.is_dir()
            && !thalweg::source::is_url(one)
            && !one.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("vrt")))
    }

    /// The `--crs` / `--z-unit` overrides.
    fn open_options(&self) -> anyhow::Result<OpenOptions> {
        let crs = self
            .crs
            .as_deref()
            .map(Crs::parse)
            .transpose()
            .context("--crs")?;
        Ok(OpenOptions {
            crs,
            z_unit: self.z_unit.map(Into::into),
        })
    }

    /// The crop from `--bbox` or `--center` + `--radius-km`.
    pub fn crop(&self) -> anyhow::Result<Option<Crop>> {
        if let Some(b) = &self.bbox {
            let v = numbers("--bbox", b, 4)?;
            let crop = Crop::BBox {
                south: v[0],
                west: v[1],
                north: v[2],
                east: v[3],
            };
            crop.validate().context("--bbox")?;
            return Ok(Some(crop));
        }
        match (&self.center, self.radius_km) {
            (Some(c), Some(r)) => {
                let v = numbers("--center", c, 2)?;
                let crop = Crop::Center {
                    lat: v[0],
                    lon: v[1],
                    radius_m: r * 1000.0,
                };
                crop.validate().context("--center/--radius-km")?;
                Ok(Some(crop))
            }
            (None, None) => Ok(None),
            _ => bail!("--center and --radius-km go together"),
        }
    }

    /// Terrain parameters from the flags.
    pub fn terrain_params(&self) -> anyhow::Result<TerrainParams> {
        if let Some(c) = self.cell_size {
            if !(c.is_finite() && c > 0.0 && c <= MAX_CELL_SIZE_M) {
                bail!(
                    "--cell-size must be a number of metres in (0, {MAX_CELL_SIZE_M}], got {c} \
                     (a workspace needs at least 2 x 2 cells of the DEM's area)"
                );
            }
        }
        let p = TerrainParams {
            cell_size_m: self.cell_size,
            crop: self.crop()?,
            nodata: NodataPolicy {
                max_fill_cells: self.max_fill_cells,
            },
        };
        p.validate()?;
        Ok(p)
    }
}

/// Opens the DEM with the `--crs` and `--z-unit` overrides, its elevations in metres; notes the
/// vertical unit (or that it was assumed) and returns the vertical datum the file names.
pub fn open_dem(
    args: &WorkspaceArgs,
    progress: &mut dyn Progress,
) -> anyhow::Result<(dem::Dem, Option<String>)> {
    let options = args.open_options()?;
    if !args.single_file() {
        let source = open_source(args, progress)?;
        let dem = source.read_all()?;
        return Ok((dem, source.vertical_datum().map(str::to_string)));
    }
    let (dem, _, vertical) = dem::open_full(&args.dem[0], &options)?;
    note_vertical(&args.dem_label(), &vertical, progress);
    Ok((dem, vertical.datum))
}

fn note_vertical(label: &str, vertical: &dem::Vertical, progress: &mut dyn Progress) {
    if let Some(w) = vertical.warning() {
        progress.note(&format!("{label}: {w}"));
    } else if vertical.unit != dem::ZUnit::Metre {
        progress.note(&format!(
            "{label}: elevations in {} converted to metres",
            vertical.unit
        ));
    }
}

/// Opens the DEM inputs as a [`Source`] (only headers are read); notes the vertical unit of a
/// single file as [`open_dem`] does.
pub fn open_source(args: &WorkspaceArgs, progress: &mut dyn Progress) -> anyhow::Result<Source> {
    let options = args.open_options()?;
    let remote = args.remote.source_options()?;
    let source = Source::open_with(&args.dem, &options, &remote)?;
    if let Some(v) = source.vertical() {
        note_vertical(&args.dem_label(), v, progress);
    }
    Ok(source)
}

/// Opens the DEM and builds its workspace.
pub fn load_workspace(
    args: &WorkspaceArgs,
    progress: &mut dyn Progress,
) -> anyhow::Result<Terrain> {
    let params = args.terrain_params()?;
    let (dem, datum) = open_dem(args, progress)?;
    let mut terrain = Terrain::from_dem(&dem, &params, progress)
        .with_context(|| format!("{}: building the workspace", args.dem_label()))?;
    if let Some(d) = datum {
        terrain.vertical_datum = Some(d);
    }
    Ok(terrain)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct T {
        #[command(flatten)]
        ws: WorkspaceArgs,
    }

    #[test]
    fn crop_flags() {
        let t = T::try_parse_from(["t", "x.hgt", "--bbox", "-33,-70,-32.5,-69.5"]).unwrap();
        assert_eq!(
            t.ws.crop().unwrap(),
            Some(Crop::BBox {
                south: -33.0,
                west: -70.0,
                north: -32.5,
                east: -69.5
            })
        );
        let t = T::try_parse_from(["t", "x.hgt", "--center", "-32.6,-69.8", "--radius-km", "5"])
            .unwrap();
        let p = t.ws.terrain_params().unwrap();
        assert_eq!(
            p.crop,
            Some(Crop::Center {
                lat: -32.6,
                lon: -69.8,
                radius_m: 5000.0
            })
        );
        assert_eq!(p.nodata.max_fill_cells, 64);
        let t = T::try_parse_from(["t", "x.hgt", "--max-fill-cells", "0"]).unwrap();
        assert_eq!(t.ws.terrain_params().unwrap().nodata.max_fill_cells, 0);
        assert!(T::try_parse_from(["t", "x.hgt", "--center", "1,2"]).is_err());
        assert!(
            T::try_parse_from([
                "t",
                "x",
                "--bbox",
                "1,2,3,4",
                "--center",
                "1,2",
                "--radius-km",
                "1"
            ])
            .is_err()
        );
        let bad = T::try_parse_from(["t", "x.hgt", "--bbox", "1,2,3"]).unwrap();
        assert!(bad.ws.terrain_params().is_err());
        let bad = T::try_parse_from(["t", "x.hgt", "--bbox", "3,2,1,4"]).unwrap();
        assert!(bad.ws.terrain_params().is_err());
    }
}
