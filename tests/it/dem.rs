//! DEM readers and writers: the real tiles against PROVENANCE.md (and GDAL as an oracle),
//! synthetic TIFFs covering sample types, codecs, BigTIFF, pixel-is-point and multi-band, and
//! every bad input through the library and the `thalweg info` binary.

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::Command;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thalweg::dem::{self, CrsSource, Dem, DemError, OpenOptions};
use thalweg::grid::{Crs, GeoTransform, Grid, PixelIs};
use tiff::encoder::{Compression, DeflateLevel, Predictor, TiffEncoder, TiffKind, colortype};
use tiff::tags::Tag;

use crate::it::common::thalweg;

// ---------------------------------------------------------------------------------------------
// Real tiles

/// One PROVENANCE.md entry: outer bounds (west, south, east, north) with the tolerance their
/// stated precision allows, elevation range, void count and CRS.
struct Fact {
    file: &'static str,
    size: (usize, usize),
    bounds: (f64, f64, f64, f64),
    tol: f64,
    min: f32,
    max: f32,
    voids: usize,
    epsg: u32,
    crs: Option<&'static str>,
}

const H: f64 = 1.0 / 2400.0; // half an SRTM3 cell: .hgt samples sit on the degree lines

fn facts() -> Vec<Fact> {
    let hgt = |file, lon: f64, lat: f64, min, max, voids| Fact {
        file,
        size: (1201, 1201),
        bounds: (lon - H, lat - H, lon + 1.0 + H, lat + 1.0 + H),
        tol: 1e-9,
        min,
        max,
        voids,
        epsg: 4326,
        crs: None,
    };
    vec![
        hgt("S33W070.hgt", -70.0, -33.0, 1269.0, 6518.0, 19_545),
        hgt("S05W070.hgt", -70.0, -5.0, 43.0, 198.0, 8_833),
        hgt("N57E011.hgt", 11.0, 57.0, -6.0, 163.0, 0),
        Fact {
            file: "karakoram_baltoro_srtm3.tif",
            size: (860, 430),
            // UL tiepoint 76.04791703, 35.93125010 (8 decimals) plus 860 x 430 cells of 3".
            bounds: (
                76.04791703,
                35.93125010 - 430.0 / 1200.0,
                76.04791703 + 860.0 / 1200.0,
                35.93125010,
            ),
            tol: 1e-6,
            min: 3197.0,
            max: 8569.0,
            voids: 0,
            epsg: 4326,
            crs: None,
        },
        Fact {
            file: "alps_oetztal_srtm3.tif",
            size: (582, 444),
            bounds: (10.62248, 46.65668, 11.10748, 47.02668),
            tol: 6e-6,
            min: 387.0,
            max: 3727.0,
            voids: 0,
            epsg: 4326,
            crs: None,
        },
        Fact {
            file: "rockies_frontrange_srtmgl3.asc",
            size: (758, 758),
            bounds: (-105.81625, 39.83458, -105.18458, 40.46625),
            tol: 6e-6,
            min: 1547.0,
            max: 4320.0,
            voids: 0,
            epsg: 4326,
            crs: None,
        },
        Fact {
            file: "sangabriel_bigtujunga_srtm30m_utm11.tif",
            size: (1197, 643),
            bounds: (376313.655, 3788627.828, 412223.655, 3807917.828),
            tol: 1e-3,
            min: 315.0,
            max: 2295.0,
            voids: 0,
            epsg: 32611,
            crs: None,
        },
        Fact {
            file: "zion_canyons_srtm3.tif",
            size: (465, 457),
            bounds: (-113.23958, 37.13208, -112.85208, 37.51292),
            tol: 6e-6,
            min: 1024.0,
            max: 2892.0,
            voids: 0,
            epsg: 4326,
            crs: None,
        },
        Fact {
            file: "appalachians_jacksboro_fault_dem.npz",
            size: (403, 344),
            bounds: (-84.41375, 36.44625, -84.077917, 36.732917),
            tol: 1e-6,
            min: 236.0,
            max: 1076.0,
            voids: 0,
            epsg: 4326,
            crs: None,
        },
        Fact {
            file: "zurich_dhm25_lv03.tif",
            size: (399, 366),
            bounds: (677562.5, 243862.5, 687537.5, 253012.5),
            tol: 1e-3,
            min: 393.0,
            max: 870.0,
            voids: 0,
            epsg: 21781,
            crs: Some("EPSG:21781"),
        },
    ]
}

fn options(crs: Option<&str>) -> OpenOptions {
    OpenOptions {
        crs: crs.map(|c| Crs::parse(c).unwrap()),
        ..Default::default()
    }
}

#[test]
fn every_real_tile_matches_provenance() {
    let Some(dir) = crate::it::common::data_dir() else {
        return;
    };
    for f in facts() {
        let path = dir.join(f.file);
        let (d, source) = dem::open_detailed(&path, &options(f.crs))
            .unwrap_or_else(|e| panic!("{}: {e}", f.file));
        let s = d.summary().unwrap();
        assert_eq!((s.width, s.height), f.size, "{}", f.file);
        let b = s.bounds;
        for (got, want) in [
            (b.0, f.bounds.0),
            (b.1, f.bounds.1),
            (b.2, f.bounds.2),
            (b.3, f.bounds.3),
        ] {
            assert!(
                (got - want).abs() <= f.tol,
                "{}: bounds {b:?} vs {:?}",
                f.file,
                f.bounds
            );
        }
        assert_eq!(s.min_m, Some(f64::from(f.min)), "{}", f.file);
        assert_eq!(s.max_m, Some(f64::from(f.max)), "{}", f.file);
        assert_eq!(s.nodata_cells as usize, f.voids, "{}", f.file);
        assert_eq!(
            d.crs.as_ref().and_then(Crs::epsg),
            Some(f.epsg),
            "{}",
            f.file
        );
        let expected_source = match (f.crs, f.file.ends_with(".asc")) {
            (Some(_), _) => "user",
            (None, true) => "assumed",
            (None, false) => "file",
        };
        let got = match source {
            CrsSource::File => "file",
            CrsSource::User => "user",
            CrsSource::Assumed { .. } => "assumed",
        };
        assert_eq!(got, expected_source, "{}", f.file);
        assert!(d.transform.is_north_up(), "{}", f.file);
    }
}

#[test]
fn real_tile_details() {
    let Some(dir) = crate::it::common::data_dir() else {
        return;
    };
    let open = |f: &str| dem::open(dir.join(f)).unwrap();
    let andes = open("S33W070.hgt");
    assert_eq!(andes.pixel_is, PixelIs::Point);
    // The NW sample centre sits exactly on (-70, -32).
    let (x, y) = andes.transform.apply(0.5, 0.5);
    assert!((x + 70.0).abs() < 1e-12 && (y + 32.0).abs() < 1e-12);
    let tujunga = open("sangabriel_bigtujunga_srtm30m_utm11.tif");
    assert_eq!(tujunga.nodata, Some(32767.0));
    let (ew, ns) = tujunga.cell_size_m().unwrap().unwrap();
    assert_eq!((ew, ns), (30.0, 30.0));
    let ll = tujunga.bounds_lonlat().unwrap().unwrap();
    assert!(
        (ll.0 + 118.346).abs() < 2e-3 && (ll.2 + 117.953).abs() < 2e-3,
        "{ll:?}"
    );
    assert!(
        (ll.1 - 34.231).abs() < 2e-3 && (ll.3 - 34.409).abs() < 2e-3,
        "{ll:?}"
    );
    let zion = open("zion_canyons_srtm3.tif");
    assert_eq!(
        (zion.sample_type.as_str(), zion.nodata),
        ("uint16", Some(65535.0))
    );
    // Cell sizes in metres at the centre latitude, as PROVENANCE states (about 77 x 93 m).
    let (ew, ns) = andes.cell_size_m().unwrap().unwrap();
    assert!(
        (ew - 78.3).abs() < 1.0 && (ns - 92.4).abs() < 0.5,
        "{ew} {ns}"
    );
    let n57 = open("N57E011.hgt").summary().unwrap();
    assert!((n57.mean_m.unwrap() - 4.4).abs() < 0.05);
    // Zurich carries no GeoKeys.
    let e = dem::open(dir.join("zurich_dhm25_lv03.tif")).unwrap_err();
    assert!(matches!(e, DemError::MissingCrs { .. }), "{e}");
    assert!(e.to_string().contains("--crs"));
}

// ---------------------------------------------------------------------------------------------
// GDAL as an oracle

/// Whether GDAL's `tool` runs; skips (printing why) outside CI, fails under `CI=true`.
pub(crate) fn gdal_tool(tool: &str) -> bool {
    let ok = Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("CI").map_or(true, |v| v != "true"),
            "{tool} (gdal-bin) is required under CI=true"
        );
        eprintln!("skipping: {tool} (gdal-bin) not installed");
    }
    ok
}

/// `gdalinfo -json` of `path`.
pub(crate) fn gdalinfo(path: &Path, extra: &[&str]) -> serde_json::Value {
    let out = Command::new("gdalinfo")
        .arg("-json")
        .args(extra)
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "gdalinfo {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

/// Size, geotransform and nodata agree with what GDAL reads.
fn assert_like_gdal(path: &Path, d: &Dem) {
    let j = gdalinfo(path, &[]);
    let size = (
        j["size"][0].as_u64().unwrap(),
        j["size"][1].as_u64().unwrap(),
    );
    assert_eq!(
        size,
        (d.elevation.width() as u64, d.elevation.height() as u64),
        "{}",
        path.display()
    );
    let gt: Vec<f64> = j["geoTransform"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (a, b) in gt.iter().zip(d.transform.0) {
        assert!(
            close(*a, b),
            "{}: GDAL {gt:?} vs {:?}",
            path.display(),
            d.transform.0
        );
    }
    let nd = j["bands"][0]["noDataValue"].as_f64();
    match (nd, d.nodata) {
        (None, None) => {}
        (Some(a), Some(b)) => assert!(close(a, b), "{}: nodata {a} vs {b}", path.display()),
        (a, b) => panic!("{}: nodata GDAL {a:?} vs ours {b:?}", path.display()),
    }
}

#[test]
fn real_tiles_agree_with_gdalinfo() {
    let Some(dir) = crate::it::common::data_dir() else {
        return;
    };
    if !gdal_tool("gdalinfo") {
        return;
    }
    for f in facts() {
        if f.file.ends_with(".npz") {
            continue; // GDAL has no .npz driver
        }
        let path = dir.join(f.file);
        let d = dem::open_with(&path, &options(f.crs)).unwrap();
        assert_like_gdal(&path, &d);
    }
}

#[test]
fn written_rasters_agree_with_gdalinfo() {
    if !gdal_tool("gdalinfo") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let grid = Grid::from_fn(37, 23, |c, r| {
        if c == 3 && r == 4 {
            f32::NAN
        } else {
            (c * 7 + r) as f32 - 0.5
        }
    });
    let cases = [
        (
            GeoTransform::north_up(376_313.655, 3_807_917.828, 30.0, 30.0),
            Crs::utm(11, true).unwrap(),
            "32611",
        ),
        (
            GeoTransform::north_up(-70.0, -32.0, 1.0 / 1200.0, 1.0 / 1200.0),
            Crs::wgs84(),
            "4326",
        ),
    ];
    for (i, (t, crs, code)) in cases.iter().enumerate() {
        for ext in ["tif", "asc"] {
            let p = tmp.path().join(format!("w{i}.{ext}"));
            if ext == "tif" {
                dem::write_geotiff(&p, &grid, t, Some(crs), Some(-9999.0)).unwrap();
            } else {
                dem::write_asc(&p, &grid, t, Some(crs), Some(-9999.0)).unwrap();
            }
            let d = dem::open(&p).unwrap();
            assert_like_gdal(&p, &d);
            let j = gdalinfo(&p, &["-mm"]);
            let band = &j["bands"][0];
            assert_eq!(band["computedMin"].as_f64(), Some(-0.5), "{}", p.display());
            assert_eq!(band["computedMax"].as_f64(), Some(36.0 * 7.0 + 22.0 - 0.5));
            let wkt = j["coordinateSystem"]["wkt"].as_str().unwrap_or("");
            assert!(
                wkt.contains(&format!("\"EPSG\",{code}")),
                "{}: {wkt}",
                p.display()
            );
        }
    }
}

/// GDAL writes the TIFF variants the `tiff` encoder cannot: tiles, predictor 3, pixel-is-point,
/// planar multi-band, BigTIFF with LZW + predictor 2.
#[test]
fn gdal_written_variants_read_like_gdal() {
    if !gdal_tool("gdal_translate") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("src.tif");
    let grid = Grid::from_fn(300, 170, |c, r| {
        (c as f32 * 0.37).sin() * 500.0 + r as f32 * 3.25
    });
    dem::write_geotiff(
        &src,
        &grid,
        &GeoTransform::north_up(10.0, 47.0, 0.001, 0.001),
        Some(&Crs::wgs84()),
        None,
    )
    .unwrap();
    let variants: &[(&str, &[&str])] = &[
        (
            "tiled_deflate_pred3",
            &[
                "-co",
                "TILED=YES",
                "-co",
                "BLOCKXSIZE=64",
                "-co",
                "BLOCKYSIZE=32",
                "-co",
                "COMPRESS=DEFLATE",
                "-co",
                "PREDICTOR=3",
            ],
        ),
        (
            "lzw_pred3_f64",
            &[
                "-ot",
                "Float64",
                "-co",
                "COMPRESS=LZW",
                "-co",
                "PREDICTOR=3",
            ],
        ),
        (
            "big_lzw_pred2_i32",
            &[
                "-ot",
                "Int32",
                "-co",
                "BIGTIFF=YES",
                "-co",
                "COMPRESS=LZW",
                "-co",
                "PREDICTOR=2",
            ],
        ),
        (
            "packbits_i16_tiled",
            &[
                "-ot",
                "Int16",
                "-co",
                "COMPRESS=PACKBITS",
                "-co",
                "TILED=YES",
            ],
        ),
        ("point", &["-mo", "AREA_OR_POINT=Point"]),
        (
            "planar3",
            &["-b", "1", "-b", "1", "-b", "1", "-co", "INTERLEAVE=BAND"],
        ),
        (
            "pixel3_u16",
            &[
                "-ot",
                "UInt16",
                "-b",
                "1",
                "-b",
                "1",
                "-b",
                "1",
                "-co",
                "INTERLEAVE=PIXEL",
                "-a_nodata",
                "7",
            ],
        ),
        ("u8", &["-ot", "Byte", "-scale", "-500", "1100", "0", "200"]),
    ];
    for (name, args) in variants {
        let p = tmp.path().join(format!("{name}.tif"));
        let out = Command::new("gdal_translate")
            .args(["-q"])
            .args(*args)
            .arg(&src)
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let d = dem::open(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_like_gdal(&p, &d);
        let j = gdalinfo(&p, &["-mm"]);
        let (lo, hi) = (
            j["bands"][0]["computedMin"].as_f64().unwrap(),
            j["bands"][0]["computedMax"].as_f64().unwrap(),
        );
        let s = d.summary().unwrap();
        // gdalinfo prints computed extremes to 3 decimals.
        assert!(
            (s.min_m.unwrap() - lo).abs() < 1e-3 && (s.max_m.unwrap() - hi).abs() < 1e-3,
            "{name}: {s:?} vs {lo} {hi}"
        );
        if *name == "point" {
            assert_eq!(d.pixel_is, PixelIs::Point);
        }
        if name.starts_with("tiled") || name.starts_with("lzw") {
            assert_eq!(d.elevation.data(), grid.data(), "{name}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Synthetic TIFFs with the tiff encoder (no GDAL needed)

/// Writes a TIFF with GeoTIFF tags; `raster_type` 1 = area, 2 = point; `None` geokeys = no CRS.
fn write_tiff<C, K>(
    enc: &mut TiffEncoder<&mut Cursor<Vec<u8>>, K>,
    w: u32,
    h: u32,
    data: &[C::Inner],
    geokeys: Option<&[u16]>,
    nodata: Option<&str>,
) where
    C: colortype::ColorType,
    K: TiffKind,
    [C::Inner]: tiff::encoder::TiffValue,
{
    let mut img = enc.new_image::<C>(w, h).unwrap();
    let dir = img.encoder();
    dir.write_tag(Tag::ModelPixelScaleTag, &[25.0f64, 25.0, 0.0][..])
        .unwrap();
    dir.write_tag(
        Tag::ModelTiepointTag,
        &[0.0f64, 0.0, 0.0, 677_562.5, 253_012.5, 0.0][..],
    )
    .unwrap();
    if let Some(k) = geokeys {
        dir.write_tag(Tag::GeoKeyDirectoryTag, k).unwrap();
    }
    if let Some(n) = nodata {
        dir.write_tag(Tag::GdalNodata, n).unwrap();
    }
    img.write_data(data).unwrap();
}

const KEYS_21781_AREA: [u16; 12] = [1, 1, 0, 2, 1024, 0, 1, 1, 3072, 0, 1, 21781];
const KEYS_21781_POINT: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 2, 3072, 0, 1, 21781];

fn tiff_bytes<C>(
    w: u32,
    h: u32,
    data: &[C::Inner],
    (comp, pred, big): (Compression, Predictor, bool),
    keys: Option<&[u16]>,
    nodata: Option<&str>,
) -> Vec<u8>
where
    C: colortype::ColorType,
    [C::Inner]: tiff::encoder::TiffValue,
{
    let mut cur = Cursor::new(Vec::new());
    if big {
        let mut e = TiffEncoder::new_big(&mut cur)
            .unwrap()
            .with_compression(comp)
            .with_predictor(pred);
        write_tiff::<C, _>(&mut e, w, h, data, keys, nodata);
    } else {
        let mut e = TiffEncoder::new(&mut cur)
            .unwrap()
            .with_compression(comp)
            .with_predictor(pred);
        write_tiff::<C, _>(&mut e, w, h, data, keys, nodata);
    }
    cur.into_inner()
}

fn save(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn sample_types_codecs_and_bigtiff() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (53u32, 41u32);
    let n = (w * h) as usize;
    let vals: Vec<i64> = (0..n as i64).map(|i| (i * 37) % 120).collect();
    let codecs = [
        Compression::Uncompressed,
        Compression::Lzw,
        Compression::Deflate(DeflateLevel::Fast),
        Compression::Packbits,
    ];
    let keys = Some(&KEYS_21781_AREA[..]);
    let mut count = 0;
    for (ci, comp) in codecs.into_iter().enumerate() {
        for big in [false, true] {
            for pred in [Predictor::None, Predictor::Horizontal] {
                let mut files: Vec<(&str, Vec<u8>)> = vec![
                    (
                        "uint8",
                        tiff_bytes::<colortype::Gray8>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as u8).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("7"),
                        ),
                    ),
                    (
                        "int8",
                        tiff_bytes::<colortype::GrayI8>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as i8 - 60).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("-53"),
                        ),
                    ),
                    (
                        "uint16",
                        tiff_bytes::<colortype::Gray16>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as u16 * 500).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("3500"),
                        ),
                    ),
                    (
                        "int16",
                        tiff_bytes::<colortype::GrayI16>(
                            w,
                            h,
                            &vals
                                .iter()
                                .map(|&v| v as i16 * 70 - 400)
                                .collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("90"),
                        ),
                    ),
                    (
                        "uint32",
                        tiff_bytes::<colortype::Gray32>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as u32 * 9).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("63"),
                        ),
                    ),
                    (
                        "int32",
                        tiff_bytes::<colortype::GrayI32>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as i32 * 9 - 100).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("-37"),
                        ),
                    ),
                ];
                if pred == Predictor::None {
                    files.push((
                        "float32",
                        tiff_bytes::<colortype::Gray32Float>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as f32 * 0.5).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("3.5"),
                        ),
                    ));
                    files.push((
                        "float64",
                        tiff_bytes::<colortype::Gray64Float>(
                            w,
                            h,
                            &vals.iter().map(|&v| v as f64 * 0.5).collect::<Vec<_>>(),
                            (comp, pred, big),
                            keys,
                            Some("3.5"),
                        ),
                    ));
                }
                for (ty, bytes) in files {
                    let p = save(tmp.path(), &format!("{ty}_{ci}_{big}_{pred:?}.tif"), &bytes);
                    let d = dem::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    assert_eq!(d.sample_type, ty);
                    assert_eq!(d.crs.as_ref().and_then(Crs::epsg), Some(21781));
                    assert_eq!(
                        d.transform,
                        GeoTransform::north_up(677_562.5, 253_012.5, 25.0, 25.0)
                    );
                    // Value 7 of the pattern is the nodata value in every encoding.
                    for (i, (&got, &v)) in d.elevation.data().iter().zip(&vals).enumerate() {
                        if v == 7 {
                            assert!(got.is_nan(), "{ty} cell {i}");
                        } else {
                            assert!(!got.is_nan(), "{ty} cell {i}");
                        }
                    }
                    let expect_first = match ty {
                        "int8" => -60.0,
                        "int16" => -400.0,
                        "int32" => -100.0,
                        _ => 0.0,
                    };
                    assert_eq!(d.elevation.data()[0], expect_first, "{ty}");
                    count += 1;
                }
            }
        }
    }
    assert_eq!(count, 4 * 2 * (6 * 2 + 2));
}

#[test]
fn pixel_is_point_and_multiband() {
    let tmp = tempfile::tempdir().unwrap();
    let data: Vec<i16> = (0..12).collect();
    let b = tiff_bytes::<colortype::GrayI16>(
        4,
        3,
        &data,
        (Compression::Uncompressed, Predictor::None, false),
        Some(&KEYS_21781_POINT),
        None,
    );
    let d = dem::open(save(tmp.path(), "point.tif", &b)).unwrap();
    assert_eq!(d.pixel_is, PixelIs::Point);
    // The tiepoint names the centre of pixel (0, 0): the corner is half a cell north-west.
    assert_eq!(
        d.transform,
        GeoTransform::north_up(677_550.0, 253_025.0, 25.0, 25.0)
    );
    // Three interleaved bands: band 1 is read.
    let rgb: Vec<u16> = (0..12u16).flat_map(|i| [i, 1000 + i, 2000 + i]).collect();
    let b = tiff_bytes::<colortype::RGB16>(
        4,
        3,
        &rgb,
        (Compression::Lzw, Predictor::Horizontal, false),
        Some(&KEYS_21781_AREA),
        None,
    );
    let d = dem::open(save(tmp.path(), "rgb.tif", &b)).unwrap();
    assert_eq!(
        d.elevation.data(),
        &(0..12).map(|v| v as f32).collect::<Vec<_>>()[..]
    );
}

// ---------------------------------------------------------------------------------------------
// Bad input: typed errors (library) and exit code 2 with the file and problem named (CLI)

/// A classic TIFF declaring `w` x `h` int16 pixels in one strip of 8 bytes.
fn huge_tiff(w: u32, h: u32) -> Vec<u8> {
    let entries: [(u16, u16, u32); 8] = [
        (256, 4, w),
        (257, 4, h),
        (258, 3, 16),
        (259, 3, 1),
        (262, 3, 1),
        (273, 4, 8),
        (278, 4, h),
        (279, 4, 8),
    ];
    let mut b = b"II*\0".to_vec();
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&[0; 8]); // the "strip"
    b.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, ty, v) in entries {
        b.extend_from_slice(&tag.to_le_bytes());
        b.extend_from_slice(&ty.to_le_bytes());
        b.extend_from_slice(&1u32.to_le_bytes());
        if ty == 3 {
            b.extend_from_slice(&(v as u16).to_le_bytes());
            b.extend_from_slice(&[0, 0]);
        } else {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b.extend_from_slice(&[0; 4]);
    b
}

fn no_crs_tiff() -> Vec<u8> {
    let data: Vec<i16> = (0..400).map(|i| 400 + i % 17).collect();
    tiff_bytes::<colortype::GrayI16>(
        20,
        20,
        &data,
        (Compression::Uncompressed, Predictor::None, false),
        None,
        Some("-9999"),
    )
}

const ASC_HEADER: &str =
    "ncols 3\nnrows 2\nxllcorner 600000\nyllcorner 200000\ncellsize 25\nNODATA_value -9999\n";

/// Every bad input: (file name, bytes, extra CLI args, words the message must contain).
type BadInput = (&'static str, Vec<u8>, Vec<&'static str>, Vec<&'static str>);

fn bad_inputs() -> Vec<BadInput> {
    let good = no_crs_tiff();
    let mut truncated = good.clone();
    truncated.truncate(good.len() / 2);
    let mut corrupt = good[..8].to_vec();
    corrupt.extend((0..500u32).map(|i| (i * 97 % 251) as u8));
    vec![
        (
            "truncated.tif",
            truncated,
            vec!["--crs", "EPSG:21781"],
            vec!["truncated"],
        ),
        (
            "corrupt.tif",
            corrupt,
            vec!["--crs", "EPSG:21781"],
            vec!["TIFF"],
        ),
        (
            "N46E007.hgt",
            vec![0; 1000],
            vec![],
            vec!["1000 bytes", ".hgt"],
        ),
        (
            "dem.hgt",
            vec![0; 2_884_802],
            vec![],
            vec!["dem", "N57E011"],
        ),
        (
            "garbled.asc",
            b"ncols 3\nnrows x2\nxllcorner 0\n1 2 3\n".to_vec(),
            vec![],
            vec!["line 2", "nrows"],
        ),
        ("empty.tif", vec![], vec![], vec!["empty"]),
        (
            "huge.tif",
            huge_tiff(100_000, 100_000),
            vec![],
            vec!["100000 x 100000", "limit"],
        ),
        (
            "voids.asc",
            format!("{ASC_HEADER}-9999 -9999 -9999\n-9999 -9999 -9999\n").into_bytes(),
            vec!["--crs", "EPSG:21781"],
            vec!["nodata"],
        ),
        (
            "unknown_epsg.tif",
            good.clone(),
            vec!["--crs", "EPSG:99999"],
            vec!["99999"],
        ),
        ("no_crs.tif", good, vec![], vec!["no CRS", "--crs"]),
    ]
}

#[test]
fn bad_inputs_exit_2_naming_file_and_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cases = bad_inputs();
    cases.push((
        "does_not_exist.tif",
        Vec::new(),
        vec![],
        vec!["cannot open"],
    ));
    for (name, bytes, args, words) in cases {
        let p = tmp.path().join(name);
        if name != "does_not_exist.tif" {
            std::fs::write(&p, &bytes).unwrap();
        }
        let start = std::time::Instant::now();
        let out = thalweg().arg("info").arg(&p).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(name),
            "{name}: message does not name the file: {err}"
        );
        for w in words {
            assert!(err.contains(w), "{name}: message lacks '{w}': {err}");
        }
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(
            start.elapsed().as_secs() < 5,
            "{name}: took {:?}",
            start.elapsed()
        );
    }
}

#[test]
fn bad_inputs_give_typed_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let open = |name: &str, bytes: &[u8]| dem::open(save(tmp.path(), name, bytes)).unwrap_err();
    assert!(matches!(
        open("huge.tif", &huge_tiff(100_000, 100_000)),
        DemError::TooLarge {
            width: 100_000,
            height: 100_000,
            ..
        }
    ));
    // Within the cell limit but far beyond what an 8-byte strip can hold.
    assert!(matches!(
        open("big.tif", &huge_tiff(15_000, 15_000)),
        DemError::Corrupt { .. }
    ));
    assert!(matches!(open("e.asc", b""), DemError::Empty { .. }));
    assert!(matches!(
        open("no_crs.tif", &no_crs_tiff()),
        DemError::MissingCrs { .. }
    ));
    assert!(matches!(
        open("N00E000.hgt", &[0; 10]),
        DemError::Corrupt { .. }
    ));
    let asc_big = "ncols 100000\nnrows 100000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2\n";
    assert!(matches!(
        open("big.asc", asc_big.as_bytes()),
        DemError::TooLarge { .. }
    ));
    let voids = format!("{ASC_HEADER}-9999 -9999 -9999\n-9999 -9999 -9999\n");
    let p = save(tmp.path(), "voids.asc", voids.as_bytes());
    assert!(matches!(
        dem::open_with(&p, &options(Some("EPSG:21781"))),
        Err(DemError::AllNodata { .. })
    ));
    // An ESRI grid in metres without .prj is not guessed to be lon/lat.
    let p = save(
        tmp.path(),
        "metric.asc",
        format!("{ASC_HEADER}1 2 3\n4 5 6\n").as_bytes(),
    );
    assert!(matches!(dem::open(&p), Err(DemError::MissingCrs { .. })));
    std::fs::write(
        tmp.path().join("metric.prj"),
        Crs::from_epsg(21781).unwrap().wkt().unwrap(),
    )
    .unwrap();
    assert_eq!(
        dem::open(&p).unwrap().crs.and_then(|c| c.epsg()),
        Some(21781)
    );
    assert!(matches!(
        dem::open(tmp.path().join("nope.asc")),
        Err(DemError::Io { .. })
    ));
    assert!(matches!(
        open("x.bin", b"hello world"),
        DemError::UnknownFormat { .. }
    ));
}

/// Random byte corruption of valid files of every format: the readers return `Ok` or a typed
/// error, never panic or hang.
#[test]
fn corrupted_bytes_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    // The real .npz when the data is present (the format has no writer here).
    let npz = crate::it::common::data_dir()
        .map(|d| std::fs::read(d.join("appalachians_jacksboro_fault_dem.npz")).unwrap())
        .unwrap_or_default();
    let asc = format!("{ASC_HEADER}1 2 3\n4 -9999 6.5\n").into_bytes();
    let tif = tiff_bytes::<colortype::GrayI16>(
        20,
        20,
        &(0..400).map(|i| i as i16).collect::<Vec<_>>(),
        (Compression::Lzw, Predictor::Horizontal, false),
        Some(&KEYS_21781_AREA),
        None,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (name, good) in [("f.tif", &tif), ("f.asc", &asc), ("f.npz", &npz)] {
        if good.is_empty() {
            continue;
        }
        for _ in 0..200 {
            let mut b = good.clone();
            match rng.random_range(0..3) {
                0 => {
                    for _ in 0..rng.random_range(1..8) {
                        let i = rng.random_range(0..b.len());
                        b[i] = rng.random();
                    }
                }
                1 => b.truncate(rng.random_range(0..b.len())),
                _ => {
                    let i = rng.random_range(0..b.len());
                    b[i] ^= 1 << rng.random_range(0..8);
                }
            }
            let _ = dem::open_with(save(tmp.path(), name, &b), &options(Some("EPSG:21781")));
        }
    }
}

#[test]
fn info_runs_on_every_real_tile() {
    let Some(dir) = crate::it::common::data_dir() else {
        return;
    };
    for f in facts() {
        let path = dir.join(f.file);
        let mut text = thalweg();
        text.arg("info").arg(&path);
        let mut json = thalweg();
        json.arg("info").arg(&path).arg("--json");
        if let Some(crs) = f.crs {
            text.args(["--crs", crs]);
            json.args(["--crs", crs]);
        }
        let out = text.output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}: {}",
            f.file,
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            stdout.contains(&format!("EPSG:{}", f.epsg)),
            "{}: {stdout}",
            f.file
        );
        assert!(
            stdout.contains(&format!("nodata cells   {}", f.voids)),
            "{}: {stdout}",
            f.file
        );
        let out = json.output().unwrap();
        assert!(out.status.success(), "{}", f.file);
        let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(j["width"].as_u64(), Some(f.size.0 as u64), "{}", f.file);
        assert_eq!(j["height"].as_u64(), Some(f.size.1 as u64), "{}", f.file);
        assert_eq!(
            j["nodata_cells"].as_u64(),
            Some(f.voids as u64),
            "{}",
            f.file
        );
        assert_eq!(j["min_m"].as_f64(), Some(f64::from(f.min)), "{}", f.file);
        assert_eq!(j["max_m"].as_f64(), Some(f64::from(f.max)), "{}", f.file);
        let ll = &j["bounds_lonlat_deg"];
        assert!(
            ll[0].as_f64().unwrap() < ll[2].as_f64().unwrap(),
            "{}",
            f.file
        );
        let cell = j["cell_size_m"][0].as_f64().unwrap();
        assert!((20.0..100.0).contains(&cell), "{}: cell {cell} m", f.file);
    }
}

/// Reading S33W070.hgt is part of a 150 ms budget with terrain building: keep it well under.
#[test]
fn hgt_read_is_fast() {
    let Some(p) = crate::it::common::dem("S33W070.hgt") else {
        return;
    };
    let _ = dem::open(&p).unwrap();
    let start = std::time::Instant::now();
    for _ in 0..5 {
        let d = dem::open(&p).unwrap();
        assert_eq!(d.elevation.len(), 1201 * 1201);
    }
    let per = start.elapsed() / 5;
    eprintln!("S33W070.hgt read: {per:?} per open (debug profile, opt-level 1)");
    assert!(per.as_millis() < 200, "reading S33W070.hgt took {per:?}");
}

#[test]
fn gdal_user_defined_transverse_mercators_are_read_or_refused_by_name() {
    if !gdal_tool("gdal_translate") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("src.asc");
    let grid = Grid::from_fn(40, 30, |c, r| 500.0 + c as f32 - r as f32);
    let t = GeoTransform::north_up(4.0, 46.0, 0.01, 0.01);
    dem::write::write_asc(&src, &grid, &t, Some(&Crs::wgs84()), None).unwrap();
    let with_srs = |name: &str, srs: &str| {
        let p = tmp.path().join(name);
        let out = Command::new("gdal_translate")
            .args([
                "-q", "-a_srs", srs, "-a_ullr", "400000", "5000000", "440000", "4970000",
            ])
            .arg(&src)
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        p
    };
    // A WGS 84 transverse Mercator with UTM-like false origin: the exact series.
    let p = with_srs(
        "tm.tif",
        "+proj=tmerc +lat_0=0 +lon_0=6 +k=0.9998 +x_0=500000 +y_0=0 +datum=WGS84 +units=m",
    );
    let d = dem::open(&p).unwrap();
    let crs = d.crs.clone().unwrap();
    let tm = thalweg::terrain::utm::Utm::from_crs(&crs).expect("read as the exact series");
    assert_eq!((tm.central_meridian_deg(), tm.k0()), (6.0, 0.9998));
    assert_like_gdal(&p, &d);
    // Another origin on WGS 84: read, through proj4rs, and placed like PROJ places it.
    let p = with_srs(
        "tm_gen.tif",
        "+proj=tmerc +lat_0=10 +lon_0=-2 +k=0.9996 +x_0=300000 +y_0=0 +datum=WGS84 +units=m",
    );
    let d = dem::open(&p).unwrap();
    let crs = d.crs.clone().unwrap();
    assert!(crs.proj4().contains("+lat_0=10") && crs.epsg().is_none());
    let out = Command::new("gdaltransform")
        .args(["-s_srs", crs.proj4(), "-t_srs", "EPSG:4326", "-output_xy"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .and_then(|mut c| {
            use std::io::Write as _;
            c.stdin.take().unwrap().write_all(b"420000 4980000\n")?;
            c.wait_with_output()
        })
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let (lon, lat) = crs.to_lonlat(420_000.0, 4_980_000.0).unwrap();
    assert!(
        (lon - v[0]).abs() < 1e-6 && (lat - v[1]).abs() < 1e-6,
        "{lon},{lat} vs {v:?}"
    );
    // Not on WGS 84: refused, naming why.
    let p = with_srs(
        "airy.tif",
        "+proj=tmerc +lat_0=49 +lon_0=-2 +k=0.9996012717 +x_0=400000 +y_0=-100000 +ellps=airy +units=m",
    );
    let e = dem::open(&p).unwrap_err().to_string();
    assert!(e.contains("not on WGS 84") && e.contains("--crs"), "{e}");
}
