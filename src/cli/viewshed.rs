//! `thalweg viewshed`: the terrain-masking altitude field of one or more threats, as a
//! georeferenced raster (lowest altitude MSL at which an aircraft over each cell is seen by some
//! threat; nodata beyond every threat's range) and a PNG.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use thalweg::grid::Grid;
use thalweg::progress::Progress;
use thalweg::terrain::{self, Terrain};
use thalweg::visibility::{Masking, Refraction, Site, SweepParams, Threat};

use super::Ctx;
use super::common::{WorkspaceArgs, load_workspace};
use super::progress::Bar;

/// Threat flags shared by `viewshed`, `plan` and `compare`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ThreatArgs {
    /// A threat (radar, observer) as LAT,LON[,HEIGHT_AGL_M[,RANGE_KM]] (defaults 10 m, 30 km).
    /// Repeat for several.
    #[arg(long, value_name = "LAT,LON[,H[,KM]]", allow_hyphen_values = true)]
    pub threat: Vec<String>,
    /// Threats from a GeoJSON file of Points with optional `height_agl_m`, `range_km`, `name`,
    /// `weight` properties.
    #[arg(long, value_name = "FILE.geojson")]
    pub threats: Option<PathBuf>,
}

impl ThreatArgs {
    /// The threats named by the flags, in order (`--threat` first, then the file).
    pub fn threats(&self) -> anyhow::Result<Vec<Threat>> {
        let mut out = Vec::new();
        for (i, s) in self.threat.iter().enumerate() {
            out.push(Threat::parse(s, format!("T{}", i + 1)).context("--threat")?);
        }
        if let Some(p) = &self.threats {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the threats file", p.display()))?;
            out.extend(
                Threat::from_geojson(&text, out.len())
                    .with_context(|| format!("{}", p.display()))?,
            );
        }
        Ok(out)
    }

    /// The threats placed in `terrain`.
    pub fn sites(&self, terrain: &Terrain) -> anyhow::Result<Vec<Site>> {
        self.threats()?
            .iter()
            .map(|t| t.site(terrain).map_err(anyhow::Error::from))
            .collect()
    }
}

/// Arguments of `thalweg viewshed`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    workspace: WorkspaceArgs,
    #[command(flatten)]
    threats: ThreatArgs,
    /// Effective Earth radius factor k (4/3 = standard refraction; `inf` = flat Earth).
    #[arg(long, value_name = "K", default_value_t = 4.0 / 3.0)]
    k_factor: f64,
    /// The masking altitude raster (m MSL): `.tif` (GeoTIFF float32) or `.asc`.
    #[arg(long, value_name = "FILE")]
    raster: Option<PathBuf>,
    /// A PNG of the field: hillshade tinted by the masking height above ground.
    #[arg(long, value_name = "FILE")]
    png: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    if args.raster.is_none() && args.png.is_none() {
        bail!("nothing to write: give --raster FILE and/or --png FILE");
    }
    if args.threats.threats()?.is_empty() {
        bail!("no threats: give --threat LAT,LON[,HEIGHT_AGL_M[,RANGE_KM]] or --threats FILE");
    }
    let params = SweepParams {
        refraction: Refraction { k: args.k_factor },
        ..SweepParams::default()
    };
    params.validate()?;
    let mut bar = Bar::new(ctx.progress);
    let terrain = load_workspace(&args.workspace, &mut bar)?;
    let sites = args.threats.sites(&terrain)?;
    let t0 = std::time::Instant::now();
    let masking = Masking::compute(&terrain, &sites, &params, &mut bar)?;
    let secs = t0.elapsed().as_secs_f64();
    let field = masking.combined(&terrain);
    if let Some(path) = &args.raster {
        let mut g = field.clone();
        for v in g.data_mut() {
            if v.is_infinite() {
                *v = f32::NAN;
            }
        }
        write_raster(path, &terrain, &g)?;
    }
    if let Some(path) = &args.png {
        write_png(path, &terrain, &field, &sites)?;
    }
    let in_range = field.data().iter().filter(|v| v.is_finite()).count();
    let ground_seen = field
        .data()
        .iter()
        .zip(terrain.elevation().data())
        .filter(|(m, g)| m.is_finite() && **m <= **g + 0.5)
        .count();
    bar.note(&format!(
        "{} threat(s), masking fields in {:.3} s: {} cells in range, ground seen at {} ({:.1} %)",
        sites.len(),
        secs,
        in_range,
        ground_seen,
        100.0 * ground_seen as f64 / in_range.max(1) as f64
    ));
    Ok(ExitCode::SUCCESS)
}

/// A temporary path beside `path` (same folder, so the final rename is atomic).
fn temp_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes with `f` into a temporary file beside `path`, syncs, and renames it into place.
fn atomic(path: &Path, f: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<()> {
    let tmp = temp_beside(path);
    let r = f(&tmp).and_then(|()| {
        std::fs::File::open(&tmp)
            .and_then(|file| file.sync_all())
            .with_context(|| format!("{}: syncing", tmp.display()))?;
        std::fs::rename(&tmp, path)
            .with_context(|| format!("{}: renaming into place", path.display()))
    });
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

/// Writes a workspace-aligned raster (`.tif`/`.tiff` GeoTIFF or `.asc`), atomically.
fn write_raster(path: &Path, terrain: &Terrain, grid: &Grid<f32>) -> anyhow::Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let t = terrain.geotransform();
    let nodata = Some(-9999.0);
    match ext.as_deref() {
        Some("tif" | "tiff") => atomic(path, |tmp| {
            thalweg::dem::write::write_geotiff(tmp, grid, &t, Some(terrain.crs()), nodata)?;
            Ok(())
        }),
        Some("asc") => {
            // The .prj goes beside the final name.
            thalweg::dem::write::write_asc(path, grid, &t, Some(terrain.crs()), nodata)?;
            Ok(())
        }
        _ => bail!(
            "{}: unknown raster extension; use .tif (GeoTIFF) or .asc (ESRI ASCII grid)",
            path.display()
        ),
    }
}

/// Colour of a masking height above ground (m): red at the ground, through orange and yellow
/// to green at 300 m and blue from 1000 m.
fn ramp(agl: f64) -> [u8; 3] {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [215.0, 25.0, 28.0]),
        (50.0, [253.0, 174.0, 97.0]),
        (150.0, [255.0, 255.0, 150.0]),
        (300.0, [100.0, 200.0, 100.0]),
        (1000.0, [43.0, 100.0, 200.0]),
    ];
    let a = agl.max(0.0);
    for w in STOPS.windows(2) {
        if a <= w[1].0 {
            let t = (a - w[0].0) / (w[1].0 - w[0].0);
            return std::array::from_fn(|i| {
                (w[0].1[i] + t * (w[1].1[i] - w[0].1[i])).round() as u8
            });
        }
    }
    STOPS[4].1.map(|v| v as u8)
}

/// Hillshade tinted by the masking height above ground inside the threats' ranges, grey outside,
/// threat sites as black squares with a white border.
fn write_png(
    path: &Path,
    terrain: &Terrain,
    field: &Grid<f32>,
    sites: &[Site],
) -> anyhow::Result<()> {
    let shade = terrain::hillshade(terrain, 315.0, 45.0, 1.0);
    let (w, h) = (terrain.width(), terrain.height());
    let mut px = vec![0u8; w * h * 3];
    for r in 0..h {
        for c in 0..w {
            let s = f64::from(*shade.at(c, r));
            let g = f64::from(*terrain.elevation().at(c, r));
            let m = f64::from(*field.at(c, r));
            let rgb = if s.is_nan() || g.is_nan() {
                [20, 30, 70]
            } else {
                let grey = 40.0 + 200.0 * s;
                if m.is_finite() {
                    let t = ramp(m - g);
                    t.map(|v| (0.55 * f64::from(v) + 0.45 * grey).round() as u8)
                } else {
                    let v = grey.round() as u8;
                    [v, v, v]
                }
            };
            px[(r * w + c) * 3..][..3].copy_from_slice(&rgb);
        }
    }
    for s in sites {
        if let Some((c, r)) = terrain.cell_of(s.x, s.y) {
            let rad = (w.max(h) / 150).max(2) as i64;
            for dr in -rad - 1..=rad + 1 {
                for dc in -rad - 1..=rad + 1 {
                    let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                    if cc < 0 || rr < 0 || cc >= w as i64 || rr >= h as i64 {
                        continue;
                    }
                    let edge = dr.abs() > rad || dc.abs() > rad;
                    let v = if edge { 255 } else { 0 };
                    px[(rr as usize * w + cc as usize) * 3..][..3].copy_from_slice(&[v, v, v]);
                }
            }
        }
    }
    let (wu, hu) = (u32::try_from(w)?, u32::try_from(h)?);
    atomic(path, |tmp| {
        let file = std::fs::File::create(tmp).with_context(|| format!("{}", tmp.display()))?;
        let mut out = std::io::BufWriter::new(file);
        {
            let mut enc = png::Encoder::new(&mut out, wu, hu);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut wr = enc.write_header()?;
            wr.write_image_data(&px)?;
            wr.finish()?;
        }
        out.flush()?;
        Ok(())
    })
    .with_context(|| format!("{}: writing the PNG", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_runs_red_to_blue() {
        assert_eq!(ramp(-5.0), [215, 25, 28]);
        assert_eq!(ramp(5000.0), [43, 100, 200]);
        let mid = ramp(100.0);
        assert!(mid[0] > 200 && mid[1] > 150);
    }
}
