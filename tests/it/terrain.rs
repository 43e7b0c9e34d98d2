//! The metric workspace on real tiles and synthetic terrain: reprojection, crops, nodata,
//! distances against the WGS 84 geodesic, and the demo command.

use geographiclib_rs::{DirectGeodesic, Geodesic, InverseGeodesic};
use thalweg::dem::{self, Dem, DemFormat};
use thalweg::grid::{Crs, GeoTransform, Grid, PixelIs};
use thalweg::progress::NoProgress;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::terrain::{Crop, Terrain, TerrainParams};

use super::common;

/// Worst relative error between workspace distance and geodesic distance for 100 km chords
/// through `(lat, lon)` in eight directions.
fn worst_distance_error(t: &Terrain, lat: f64, lon: f64) -> f64 {
    let g = Geodesic::wgs84();
    let mut worst = 0.0f64;
    for k in 0..8 {
        let az = k as f64 * 22.5;
        let (lat1, lon1): (f64, f64) = g.direct(lat, lon, az + 180.0, 50_000.0);
        let (lat2, lon2): (f64, f64) = g.direct(lat, lon, az, 50_000.0);
        let s12: f64 = g.inverse(lat1, lon1, lat2, lon2);
        let (x1, y1) = t.from_latlon(lat1, lon1).unwrap();
        let (x2, y2) = t.from_latlon(lat2, lon2).unwrap();
        let d = (x2 - x1).hypot(y2 - y1);
        worst = worst.max((d - s12).abs() / s12);
        // And back: the conversions invert each other.
        let (la, lo) = t.to_latlon(x1, y1).unwrap();
        assert!((la - lat1).abs() < 1e-9 && (lo - lon1).abs() < 1e-9);
    }
    worst
}

#[test]
fn s33w070_builds_a_utm_workspace_with_voids_handled() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let dem = dem::open(&path).unwrap();
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    assert_eq!(t.crs().epsg(), Some(32719));
    assert_eq!(t.cell_size(), 85.0);
    // About 94 km x 111 km.
    let (w_m, h_m) = t.extent();
    assert!((93_000.0..97_000.0).contains(&w_m), "{w_m}");
    assert!((110_000.0..113_000.0).contains(&h_m), "{h_m}");
    let n = t.nodata;
    assert_eq!(n.source_nodata_cells, 19_545);
    assert!(n.void_regions > 10);
    assert!(n.filled_cells > 0 && n.filled_cells < 19_545);
    assert!(n.no_fly_cells > n.outside_cells && n.outside_cells > 0);
    // Nodata is never low ground: the filled and resampled surface stays within the tile's
    // real elevation range (PROVENANCE: 1269 .. 6518 m).
    let (lo, hi) = t.elevation_range();
    assert!(lo >= 1268.5 && hi <= 6518.5, "{lo} {hi}");
    // Workspace distances agree with the geodesic to 0.1 % over 100 km.
    let e = worst_distance_error(&t, -32.5, -69.5);
    assert!(e < 1e-3, "relative distance error {e}");
    // The geotransform places cell centres where to_latlon says.
    let gt = t.geotransform();
    let (ce, cn) = gt.apply(10.5, 20.5);
    let (x, y) = t.cell_center(10, 20);
    assert!((ce - t.origin().0 - x).abs() < 1e-6 && (cn - t.origin().1 - y).abs() < 1e-6);
}

#[test]
fn s33w070_crops_agree_with_the_full_workspace() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let dem = dem::open(&path).unwrap();
    let full = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    for crop in [
        Crop::Center {
            lat: -32.82,
            lon: -69.6,
            radius_m: 10_000.0,
        },
        // The high, void-rich west side.
        Crop::BBox {
            south: -32.75,
            west: -70.0,
            north: -32.55,
            east: -69.8,
        },
    ] {
        let p = TerrainParams {
            crop: Some(crop),
            ..TerrainParams::default()
        };
        let c = Terrain::from_dem(&dem, &p, &mut NoProgress).unwrap();
        assert_eq!(c.crs(), full.crs());
        if let Crop::Center { radius_m, .. } = crop {
            let (w, _) = c.extent();
            assert!((w - 2.0 * radius_m).abs() <= 2.0 * 85.0, "{w}");
        }
        // Same lattice (both snapped to whole cells in the same zone): same values and the
        // same no-fly cells, so a crop never changes how a void is treated.
        let (dx, dy) = (
            c.origin().0 - full.origin().0,
            c.origin().1 - full.origin().1,
        );
        let (mut compared, mut nan_mismatch) = (0, 0);
        // The outer ring of a crop may stand higher than the same cells of the full workspace:
        // the conservative envelope also covers the half-cell border strip beyond the last
        // nodes, where the full workspace has more squares (terrain::envelope).
        for r in 1..c.height() - 1 {
            for col in 1..c.width() - 1 {
                let (x, y) = c.cell_center(col, r);
                let Some((fc, fr)) = full.cell_of(x + dx, y + dy) else {
                    continue;
                };
                let a = *c.elevation().at(col, r);
                let b = *full.elevation().at(fc, fr);
                if a.is_nan() != b.is_nan() {
                    nan_mismatch += 1;
                } else if a.is_finite() {
                    assert!((a - b).abs() < 0.05, "{a} {b} at {col},{r}");
                    compared += 1;
                }
            }
        }
        assert_eq!(nan_mismatch, 0, "{crop}");
        assert!(compared > 10_000);
    }
}

/// The Karakoram tile's georeference (PROVENANCE: 860 x 430 at 3", UL 76.04791703,
/// 35.93125010, EPSG:4326) on an in-memory DEM, until the GeoTIFF reader is merged.
fn karakoram_like() -> Dem {
    let step = 1.0 / 1200.0;
    let t = GeoTransform::north_up(76.047_917_03, 35.931_250_10, step, step);
    Dem {
        elevation: Grid::from_fn(860, 430, |c, r| 4000.0 + (c as f32) - (r as f32)),
        transform: t,
        crs: Some(Crs::wgs84()),
        nodata: Some(-32768.0),
        pixel_is: PixelIs::Area,
        format: DemFormat::Memory,
        sample_type: "int16".into(),
        path: "karakoram_baltoro_srtm3.tif".into(),
    }
}

#[test]
fn karakoram_distances_match_the_geodesic() {
    let dem = karakoram_like();
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    assert_eq!(t.crs().epsg(), Some(32643));
    // 75.2 m x 92.4 m at 35.75 N: geometric mean 83.4 -> 83 m (rounded).
    assert_eq!(t.cell_size(), 83.0);
    assert_eq!(t.nodata.source_nodata_cells, 0);
    let e = worst_distance_error(&t, 35.75, 76.4);
    assert!(e < 1e-3, "relative distance error {e}");
}

#[test]
fn synthetic_distances_match_the_geodesic() {
    let t = synthetic::generate(&SyntheticParams {
        width: 64,
        height: 64,
        iterations: 5,
        ..SyntheticParams::default()
    })
    .unwrap();
    let (w, h) = t.extent();
    let (lat, lon) = t.to_latlon(w / 2.0, h / 2.0).unwrap();
    let e = worst_distance_error(&t, lat, lon);
    assert!(e < 1e-3, "relative distance error {e}");
}

/// A geographic DEM 4°E–8°E, 44–46°N (30″ samples): across the UTM zone 31/32 boundary at 6°E,
/// 320 km east–west.
fn across_zones() -> Dem {
    let step = 1.0 / 120.0;
    let t = GeoTransform::north_up(4.0, 46.0, step, step);
    Dem {
        elevation: Grid::from_fn(480, 240, |c, r| {
            let (x, y) = (c as f32 / 480.0, r as f32 / 240.0);
            800.0 + 600.0 * (9.0 * x).sin() * (7.0 * y).cos() + 200.0 * x
        }),
        transform: t,
        crs: Some(Crs::wgs84()),
        nodata: None,
        pixel_is: PixelIs::Area,
        format: DemFormat::Memory,
        sample_type: "float32".into(),
        path: "across_zones.tif".into(),
    }
}

#[test]
fn an_area_across_utm_zones_gets_a_centred_transverse_mercator_true_to_scale() {
    use thalweg::terrain::utm::{MAX_SCALE_ERROR, Utm};
    let dem = across_zones();
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    // Not a UTM zone: a transverse Mercator on the area's middle meridian, scale below 1.
    assert_eq!(t.crs().epsg(), None, "{}", t.crs());
    let tm = Utm::from_crs(t.crs()).expect("the workspace CRS is a transverse Mercator");
    assert!(
        (tm.central_meridian_deg() - 6.0).abs() < 0.006,
        "{}",
        t.crs()
    );
    assert!(tm.k0() < 1.0);
    // Distances agree with the geodesic within 0.1 % everywhere, edges included, where UTM
    // zone 32 (the zone of the centre, 6.0°E) is off by 0.16 % at 4°E.
    for (lat, lon) in [
        (45.0, 6.0),
        (45.0, 4.5),
        (45.0, 7.5),
        (44.5, 4.6),
        (45.5, 7.4),
    ] {
        let e = worst_distance_error(&t, lat, lon);
        assert!(
            e < MAX_SCALE_ERROR,
            "at {lat},{lon}: relative distance error {e}"
        );
    }
    let zone = Utm::for_lonlat(6.0, 45.0);
    assert!((zone.scale(4.0, 44.0) - 1.0).abs() > MAX_SCALE_ERROR);
    // A crop inside one zone keeps the zone's EPSG code.
    let inside = TerrainParams {
        crop: Some(Crop::BBox {
            south: 44.5,
            west: 4.2,
            north: 45.5,
            east: 5.2,
        }),
        ..TerrainParams::default()
    };
    let c = Terrain::from_dem(&dem, &inside, &mut NoProgress).unwrap();
    assert_eq!(c.crs().epsg(), Some(32631));
}

#[test]
fn a_transverse_mercator_workspace_raster_reads_back_and_reads_like_gdal() {
    let dem = across_zones();
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ws.tif");
    let gt = t.geotransform();
    dem::write::write_geotiff(&path, t.elevation(), &gt, Some(t.crs()), None).unwrap();
    // Our reader gives back the same projection (the exact series, not proj4rs's).
    let back = dem::open(&path).unwrap();
    assert_eq!(back.crs.as_ref(), Some(t.crs()));
    let again = Terrain::from_dem(&back, &TerrainParams::default(), &mut NoProgress).unwrap();
    assert_eq!(again.crs(), t.crs());
    assert_eq!(again.cell_size(), t.cell_size());
    // An ESRI ASCII grid gets the WKT in its .prj.
    let asc = dir.path().join("ws.asc");
    dem::write::write_asc(&asc, t.elevation(), &gt, Some(t.crs()), None).unwrap();
    let prj = std::fs::read_to_string(asc.with_extension("prj")).unwrap();
    assert!(prj.contains("Transverse_Mercator") && prj.contains("central_meridian"));
    // GDAL (an independent reader, PROJ's exact transverse Mercator) places the corners at the
    // same longitudes and latitudes as the workspace does, to a centimetre.
    if !super::dem::gdal_tool("gdalinfo") {
        return;
    }
    let j = super::dem::gdalinfo(&path, &[]);
    let wkt = j["coordinateSystem"]["wkt"].as_str().unwrap();
    assert!(
        wkt.contains("Transverse Mercator") || wkt.contains("Transverse_Mercator"),
        "{wkt}"
    );
    let ring = j["wgs84Extent"]["coordinates"][0].as_array().unwrap();
    let (w, h) = t.extent();
    // Workspace coordinates: metres from the SW corner.
    let ours = [(0.0, h), (0.0, 0.0), (w, 0.0), (w, h)];
    let mut matched = 0;
    for p in ring {
        let (lon, lat) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        if ours.iter().any(|&(x, y)| {
            let (la, lo) = t.to_latlon(x, y).unwrap();
            // gdalinfo prints 7 decimals (1 cm).
            (la - lat).abs() < 2e-7 && (lo - lon).abs() < 2e-7
        }) {
            matched += 1;
        }
    }
    let ours_ll: Vec<_> = ours
        .iter()
        .map(|&(x, y)| t.to_latlon(x, y).unwrap())
        .collect();
    assert!(
        matched >= 4,
        "GDAL's corners {ring:?} vs ours {ours_ll:?} {}",
        t.crs().proj4()
    );
}
