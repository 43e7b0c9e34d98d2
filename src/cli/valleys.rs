//! `thalweg valleys`: detect valleys and write them as GeoJSON (MultiPoint and thalweg
//! MultiLineString in lon/lat) and a
//! PNG (hillshade with the valley points in red, like the paper's Figures 6–8).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use thalweg::progress::Progress;
use thalweg::render::Figure;
use thalweg::terrain::Terrain;
use thalweg::valley::{self, Method, ValleyMap, ValleyParams};

use super::Ctx;
use super::common::{WorkspaceArgs, load_workspace};
use super::detector::DetectorArgs;
use super::progress::Bar;

/// The detector, as named on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Principal-curvature valley lines (paper Eq. 5–6).
    Curvature,
    /// Lateral obstruction over a set of headings (paper Eq. 7–9).
    Obstruction,
    /// Hydrological thalwegs (Priority-Flood, D8, accumulation).
    Flow,
    /// The three, weighted and combined by --combine-weights, --combine and --votes (the
    /// default).
    Combined,
}

/// Arguments of `thalweg valleys`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    workspace: WorkspaceArgs,
    /// Detector (the default, `curvature`, is the library's: docs/DECISIONS.md).
    #[arg(long, value_enum, default_value = "curvature")]
    method: MethodArg,
    #[command(flatten)]
    detector: DetectorArgs,
    /// Output GeoJSON (FeatureCollection: a MultiPoint of the valley cells and a MultiLineString
    /// of the thalwegs, [lon, lat]); `.geojson`/`.json`.
    #[arg(short = 'o', long, value_name = "FILE")]
    output: PathBuf,
    /// Also write a PNG: shaded relief with the valley cells in red, legend, graticule.
    #[arg(long, value_name = "FILE")]
    png: Option<PathBuf>,
    /// Also write the same picture as SVG.
    #[arg(long, value_name = "FILE")]
    svg: Option<PathBuf>,
    /// Also write the valley raster, georeferenced: `.tif` (GeoTIFF float32) or `.asc`.
    /// Values: detector score in valley cells, 0 elsewhere, nodata over no-fly cells.
    #[arg(long, value_name = "FILE")]
    raster: Option<PathBuf>,
    /// Also write the distance-to-valley raster (m), `.tif` or `.asc`.
    #[arg(long, value_name = "FILE")]
    distance_raster: Option<PathBuf>,
}

impl MethodArg {
    /// The library's method.
    pub fn method(self) -> Method {
        match self {
            MethodArg::Curvature => Method::Curvature,
            MethodArg::Obstruction => Method::Obstruction,
            MethodArg::Flow => Method::Flow,
            MethodArg::Combined => Method::Combined,
        }
    }
}

impl Args {
    /// The detection parameters from the flags.
    fn params(&self) -> anyhow::Result<ValleyParams> {
        self.detector.params(self.method.method())
    }
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let params = args.params()?;
    params.validate()?;
    check_outputs(&args)?;
    let mut bar = Bar::new(ctx.progress);
    let terrain = load_workspace(&args.workspace, &mut bar)?;
    let map = valley::detect(&terrain, &params, &mut bar)
        .with_context(|| format!("{}: detecting valleys", args.workspace.dem_label()))?;
    write_geojson(&args.output, &terrain, &map)?;
    if let Some(path) = &args.raster {
        let score = valley_raster(&terrain, &map);
        write_raster(path, &terrain, &score)?;
    }
    if let Some(path) = &args.distance_raster {
        let mut d = map.distance_grid().clone();
        for (v, z) in d.data_mut().iter_mut().zip(terrain.elevation().data()) {
            if z.is_nan() || v.is_infinite() {
                *v = f32::NAN;
            }
        }
        write_raster(path, &terrain, &d)?;
    }
    if args.png.is_some() || args.svg.is_some() {
        let fig = valley_figure(&terrain, &map)?;
        if let Some(png) = &args.png {
            fig.save_png(png)
                .with_context(|| format!("{}: writing the PNG", png.display()))?;
        }
        if let Some(svg) = &args.svg {
            fig.save_svg(svg)
                .with_context(|| format!("{}: writing the SVG", svg.display()))?;
        }
    }
    bar.note(&format!(
        "{} valley points ({}) written to {}",
        map.len(),
        map.method,
        args.output.display()
    ));
    Ok(ExitCode::SUCCESS)
}

/// Lower-case extension of `path`.
fn ext_of(path: &std::path::Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

/// Every output path and format checked before any work: nothing is written when one is bad.
fn check_outputs(args: &Args) -> anyhow::Result<()> {
    let check = |p: &std::path::Path, exts: &[&str], what: &str| -> anyhow::Result<()> {
        thalweg::atomic::check_output_path(p)?;
        match ext_of(p) {
            Some(e) if exts.contains(&e.as_str()) => Ok(()),
            e => anyhow::bail!(
                "{}: {what} must end in {} (got {})",
                p.display(),
                exts.iter()
                    .map(|x| format!(".{x}"))
                    .collect::<Vec<_>>()
                    .join(" or "),
                e.map_or("no extension".into(), |e| format!("'.{e}'"))
            ),
        }
    };
    check(
        &args.output,
        &["geojson", "json"],
        "the valley points (-o, GeoJSON)",
    )?;
    for p in [&args.raster, &args.distance_raster].into_iter().flatten() {
        check(
            p,
            &["tif", "tiff", "asc"],
            "a raster (.tif GeoTIFF or .asc ESRI ASCII)",
        )?;
    }
    if let Some(p) = &args.png {
        check(p, &["png"], "the picture (--png)")?;
    }
    if let Some(p) = &args.svg {
        check(p, &["svg"], "the picture (--svg)")?;
    }
    Ok(())
}

/// Writes the valleys as a GeoJSON FeatureCollection: one MultiPoint `[lon, lat]` of the valley
/// cell centres, and one MultiLineString of the vectorised thalwegs
/// ([`thalweg::valley::polyline`]: the mask thinned to a skeleton and traced between ends and
/// junctions).
fn write_geojson(path: &std::path::Path, terrain: &Terrain, map: &ValleyMap) -> anyhow::Result<()> {
    let coords: Vec<[f64; 2]> = map
        .points_latlon(terrain)
        .context("converting valley points to lat/lon")?
        .into_iter()
        .map(|[lat, lon]| [round7(lon), round7(lat)])
        .collect();
    let w = terrain.width();
    let mut lines = Vec::new();
    let mut vertices = 0usize;
    for line in thalweg::valley::polyline::thalweg_lines(map.mask()) {
        let mut out = Vec::with_capacity(line.len());
        for i in line {
            let (x, y) = terrain.cell_center(i % w, i / w);
            let (lat, lon) = terrain
                .to_latlon(x, y)
                .context("converting thalweg vertices to lat/lon")?;
            out.push([round7(lon), round7(lat)]);
        }
        vertices += out.len();
        lines.push(out);
    }
    let doc = serde_json::json!({
        "type": "FeatureCollection",
        "features": [{
            "type": "Feature",
            "geometry": { "type": "MultiPoint", "coordinates": coords },
            "properties": {
                "method": map.method,
                "points": coords.len(),
                "terrain": terrain.name,
                "cell_size_m": terrain.cell_size(),
            }
        }, {
            "type": "Feature",
            "geometry": { "type": "MultiLineString", "coordinates": lines },
            "properties": {
                "kind": "thalwegs",
                "method": map.method,
                "lines": lines.len(),
                "vertices": vertices,
                "terrain": terrain.name,
                "cell_size_m": terrain.cell_size(),
            }
        }]
    });
    thalweg::atomic::write_with(path, |out| {
        serde_json::to_writer(out, &doc).map_err(std::io::Error::other)
    })
    .with_context(|| format!("{}: writing GeoJSON", path.display()))?;
    Ok(())
}

/// Detector score in valley cells (at least a small positive value), 0 elsewhere, NaN over
/// no-fly cells.
fn valley_raster(terrain: &Terrain, map: &ValleyMap) -> thalweg::grid::Grid<f32> {
    let mut g = thalweg::grid::Grid::new(terrain.width(), terrain.height(), 0.0f32);
    let score = map.score();
    for (i, v) in g.data_mut().iter_mut().enumerate() {
        if terrain.elevation().data()[i].is_nan() {
            *v = f32::NAN;
        } else if map.mask().data()[i] {
            *v = score.data()[i].max(1e-6);
        }
    }
    g
}

/// Writes a workspace-aligned raster as GeoTIFF (`.tif`/`.tiff`) or ESRI ASCII (`.asc`).
fn write_raster(
    path: &std::path::Path,
    terrain: &Terrain,
    grid: &thalweg::grid::Grid<f32>,
) -> anyhow::Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let t = terrain.geotransform();
    let nodata = Some(-9999.0);
    match ext.as_deref() {
        Some("tif" | "tiff") => {
            thalweg::dem::write::write_geotiff(path, grid, &t, Some(terrain.crs()), nodata)?
        }
        Some("asc") => thalweg::dem::write::write_asc(path, grid, &t, Some(terrain.crs()), nodata)?,
        _ => anyhow::bail!(
            "{}: unknown raster extension; use .tif (GeoTIFF) or .asc (ESRI ASCII grid)",
            path.display()
        ),
    }
    Ok(())
}

/// Seven decimals (~1 cm) keep the file small without losing anything.
fn round7(v: f64) -> f64 {
    (v * 1e7).round() / 1e7
}

/// The valley picture: shaded relief with the valley cells in red, and a legend.
pub fn valley_figure(terrain: &Terrain, map: &ValleyMap) -> anyhow::Result<Figure> {
    let title = format!("Valleys of {} ({})", terrain.name, map.method);
    Ok(thalweg::render::valleys_figure(
        terrain,
        map,
        &title,
        &thalweg::render::Theme::default(),
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use thalweg::progress::NoProgress;

    #[test]
    fn geojson_and_png_outputs() {
        let t = Terrain::from_fn(60, 50, 30.0, "v", |x, y| {
            1000.0 + 0.3 * (x - 905.0).abs() + 0.05 * y
        })
        .unwrap();
        let map = valley::detect(&t, &ValleyParams::default(), &mut NoProgress).unwrap();
        assert!(map.has_valleys());
        let dir = tempfile::tempdir().unwrap();
        let gj = dir.path().join("v.geojson");
        write_geojson(&gj, &t, &map).unwrap();
        let doc: serde_json::Value =
            serde_json::from_reader(std::fs::File::open(&gj).unwrap()).unwrap();
        let coords = doc["features"][0]["geometry"]["coordinates"]
            .as_array()
            .unwrap();
        assert_eq!(coords.len(), map.len());
        assert_eq!(doc["features"][0]["geometry"]["type"], "MultiPoint");
        // The thalwegs: polylines over valley cells, every vertex a valley point.
        let th = &doc["features"][1];
        assert_eq!(th["geometry"]["type"], "MultiLineString");
        let lines = th["geometry"]["coordinates"].as_array().unwrap();
        assert!(!lines.is_empty());
        for l in lines {
            let l = l.as_array().unwrap();
            assert!(l.len() >= 2);
            for v in l {
                assert!(coords.contains(v), "{v} is not a valley point");
            }
        }
        // [lon, lat] near 3°E on the equator (the test frame).
        let lon = coords[0][0].as_f64().unwrap();
        let lat = coords[0][1].as_f64().unwrap();
        assert!((lon - 3.0).abs() < 0.1 && lat.abs() < 0.1, "{lon} {lat}");
        let fig = valley_figure(&t, &map).unwrap();
        assert!(
            fig.texts()
                .iter()
                .any(|t| t.text.starts_with("Valley cells"))
        );
        fig.save_png(&dir.path().join("v.png")).unwrap();
        fig.save_svg(&dir.path().join("v.svg")).unwrap();
    }
}
