//! GDAL VRT mosaics (`VRTDataset`): the raster size, `GeoTransform`, `SRS`, band 1's
//! `NoDataValue` and its `SimpleSource` / `ComplexSource` entries (`SourceFilename`, absolute or
//! `relativeToVRT`, `SourceBand`, `SrcRect`, `DstRect`, `NODATA`, `ScaleOffset`/`ScaleRatio`,
//! the `resampling` attribute), as `gdalbuildvrt` writes them. Parsed with `roxmltree`.
//!
//! Sources are painted in file order, later ones over earlier ones, their nodata cells
//! transparent, as GDAL does. Other source kinds (`KernelFilteredSource`, derived bands,
//! nested VRT) are refused with a message naming them.

use std::path::{Path, PathBuf};

use crate::dem::DemError;
use crate::grid::{Crs, GeoTransform};

/// Largest VRT file read (bytes).
pub const MAX_VRT_BYTES: u64 = 64 << 20;

/// Largest number of sources in one VRT.
pub const MAX_SOURCES: usize = 100_000;

/// One source of band 1.
#[derive(Debug, Clone, PartialEq)]
pub struct VrtSource {
    /// The file, resolved against the VRT's folder when `relativeToVRT="1"`.
    pub path: PathBuf,
    /// `SourceBand` (only 1 is supported).
    pub band: u32,
    /// `SrcRect` `(xOff, yOff, xSize, ySize)` in source pixels; `None`: the whole source.
    pub src_rect: Option<[f64; 4]>,
    /// `DstRect` in VRT pixels; `None`: the source's size at (0, 0).
    pub dst_rect: Option<[f64; 4]>,
    /// `NODATA` of a `ComplexSource`: source values equal to it are transparent.
    pub nodata: Option<f64>,
    /// `ScaleRatio` (default 1).
    pub scale: f64,
    /// `ScaleOffset` (default 0).
    pub offset: f64,
    /// Bilinear (`resampling="bilinear"`) rather than nearest when the rectangles' scales differ.
    pub bilinear: bool,
}

/// A parsed VRT.
#[derive(Debug, Clone)]
pub struct Vrt {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The geotransform.
    pub transform: GeoTransform,
    /// The CRS (`SRS`), when stated and understood.
    pub crs: Option<Crs>,
    /// Band 1's `NoDataValue`.
    pub nodata: Option<f64>,
    /// Band 1's sources in painting order.
    pub sources: Vec<VrtSource>,
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn corrupt(path: &Path, reason: impl Into<String>) -> DemError {
    DemError::Corrupt {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Parses `text`, the VRT at `path` (for resolving relative sources and for messages).
pub fn parse(path: &Path, text: &str) -> Result<Vrt, DemError> {
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| corrupt(path, format!("not a readable VRT (XML: {e})")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "VRTDataset" {
        return Err(corrupt(
            path,
            format!(
                "not a GDAL VRT: the root element is <{}>, not <VRTDataset>",
                root.tag_name().name()
            ),
        ));
    }
    let size = |name: &str| -> Result<usize, DemError> {
        root.attribute(name)
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&v| v > 0)
            .ok_or_else(|| corrupt(path, format!("<VRTDataset> needs a positive {name}")))
    };
    let (width, height) = (size("rasterXSize")?, size("rasterYSize")?);
    let gt = child(root, "GeoTransform")
        .and_then(|n| n.text())
        .ok_or_else(|| corrupt(path, "the VRT has no <GeoTransform>"))?;
    let v: Vec<f64> = gt
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            corrupt(
                path,
                format!("<GeoTransform> '{}' is not 6 numbers", gt.trim()),
            )
        })?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(corrupt(
            path,
            format!("<GeoTransform> '{}' is not 6 finite numbers", gt.trim()),
        ));
    }
    let transform = GeoTransform([v[0], v[1], v[2], v[3], v[4], v[5]]);
    let crs = match child(root, "SRS").and_then(|n| n.text()) {
        None => None,
        Some(s) => Some(srs(path, s.trim())?),
    };
    let band = root
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "VRTRasterBand")
        .find(|b| b.attribute("band").is_none_or(|v| v.trim() == "1"))
        .ok_or_else(|| corrupt(path, "the VRT has no <VRTRasterBand band=\"1\">"))?;
    if let Some(sub) = band.attribute("subClass") {
        return Err(corrupt(
            path,
            format!("band 1 is a {sub}, which is not supported (only plain source bands)"),
        ));
    }
    let num = |n: Option<roxmltree::Node<'_, '_>>, what: &str| -> Result<Option<f64>, DemError> {
        match n.and_then(|n| n.text()) {
            None => Ok(None),
            Some(t) => {
                let t = t.trim();
                if t.eq_ignore_ascii_case("nan") {
                    return Ok(Some(f64::NAN));
                }
                t.parse::<f64>()
                    .map(Some)
                    .map_err(|_| corrupt(path, format!("<{what}> '{t}' is not a number")))
            }
        }
    };
    let nodata = num(child(band, "NoDataValue"), "NoDataValue")?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut sources = Vec::new();
    for s in band.children().filter(|c| c.is_element()) {
        let kind = s.tag_name().name();
        match kind {
            "SimpleSource" | "ComplexSource" => {}
            "KernelFilteredSource" | "AveragedSource" | "NoDataFromMaskSource" => {
                return Err(corrupt(
                    path,
                    format!("<{kind}> sources are not supported (SimpleSource, ComplexSource)"),
                ));
            }
            _ => continue,
        }
        if sources.len() >= MAX_SOURCES {
            return Err(corrupt(
                path,
                format!("more than {MAX_SOURCES} sources in one VRT"),
            ));
        }
        let f = child(s, "SourceFilename")
            .ok_or_else(|| corrupt(path, format!("a <{kind}> has no <SourceFilename>")))?;
        let name = f.text().unwrap_or("").trim();
        if name.is_empty() {
            return Err(corrupt(
                path,
                format!("a <{kind}> has an empty <SourceFilename>"),
            ));
        }
        if name.starts_with("/vsi") || name.contains("://") {
            return Err(corrupt(
                path,
                format!(
                    "source '{name}': GDAL virtual file systems and URLs inside a VRT are not supported"
                ),
            ));
        }
        let relative = f
            .attribute("relativeToVRT")
            .is_some_and(|v| v.trim() == "1");
        let file = if relative {
            dir.join(name)
        } else {
            PathBuf::from(name)
        };
        let band_no = match child(s, "SourceBand").and_then(|n| n.text()) {
            None => 1,
            Some(t) => t.trim().parse::<u32>().map_err(|_| {
                corrupt(
                    path,
                    format!("<SourceBand> '{}' is not a band number", t.trim()),
                )
            })?,
        };
        if band_no != 1 {
            return Err(corrupt(
                path,
                format!(
                    "source '{}' uses band {band_no}; only band 1 of a source is read",
                    file.display()
                ),
            ));
        }
        let rect = |name: &str| -> Result<Option<[f64; 4]>, DemError> {
            let Some(r) = child(s, name) else {
                return Ok(None);
            };
            let mut out = [0.0; 4];
            for (i, a) in ["xOff", "yOff", "xSize", "ySize"].iter().enumerate() {
                out[i] = r
                    .attribute(*a)
                    .and_then(|v| v.trim().parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| corrupt(path, format!("<{name}> needs a numeric {a}")))?;
            }
            if out[2] <= 0.0 || out[3] <= 0.0 {
                return Err(corrupt(path, format!("<{name}> has a non-positive size")));
            }
            Ok(Some(out))
        };
        let resampling = s
            .attribute("resampling")
            .unwrap_or("nearest")
            .to_ascii_lowercase();
        let bilinear = match resampling.as_str() {
            "nearest" | "near" => false,
            "bilinear" => true,
            other => {
                return Err(corrupt(
                    path,
                    format!("resampling=\"{other}\" is not supported (nearest, bilinear)"),
                ));
            }
        };
        let scale = num(child(s, "ScaleRatio"), "ScaleRatio")?.unwrap_or(1.0);
        let offset = num(child(s, "ScaleOffset"), "ScaleOffset")?.unwrap_or(0.0);
        if !(scale.is_finite() && offset.is_finite()) {
            return Err(corrupt(path, "ScaleRatio/ScaleOffset must be finite"));
        }
        if child(s, "LUT").is_some() || child(s, "Exponent").is_some() {
            return Err(corrupt(
                path,
                "a <ComplexSource> with <LUT> or <Exponent> is not supported",
            ));
        }
        sources.push(VrtSource {
            path: file,
            band: band_no,
            src_rect: rect("SrcRect")?,
            dst_rect: rect("DstRect")?,
            nodata: if kind == "ComplexSource" {
                num(child(s, "NODATA"), "NODATA")?
            } else {
                None
            },
            scale,
            offset,
            bilinear,
        });
    }
    if sources.is_empty() {
        return Err(corrupt(
            path,
            "band 1 of the VRT has no SimpleSource or ComplexSource",
        ));
    }
    Ok(Vrt {
        width,
        height,
        transform,
        crs,
        nodata,
        sources,
    })
}

/// The CRS of an `<SRS>`: WKT with an EPSG authority, `EPSG:n`, or a PROJ string.
fn srs(path: &Path, s: &str) -> Result<Crs, DemError> {
    if let Some(code) = crate::dem::asc::epsg_from_wkt(s) {
        return Crs::from_epsg(code).map_err(|source| DemError::Crs {
            path: path.to_path_buf(),
            source,
        });
    }
    Crs::parse(s).map_err(|_| DemError::UnreadableCrs {
        path: path.to_path_buf(),
        detail: format!(
            "the <SRS> '{}' names no EPSG authority",
            s.chars().take(80).collect::<String>()
        ),
    })
}

/// Writes a VRT as `gdalbuildvrt` does (one `ComplexSource` per file, sources relative to the
/// VRT when they are in its folder): used by tests and by anyone who wants to save a folder as
/// a mosaic.
#[allow(clippy::too_many_arguments)]
pub fn to_xml(
    width: usize,
    height: usize,
    transform: &GeoTransform,
    epsg: Option<u32>,
    nodata: Option<f64>,
    sources: &[(String, bool, [usize; 4], [usize; 4])],
) -> String {
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
            .replace('"', "&quot;")
    };
    let t = transform.0;
    let mut x = format!("<VRTDataset rasterXSize=\"{width}\" rasterYSize=\"{height}\">\n");
    if let Some(code) = epsg {
        x += &format!("  <SRS dataAxisToSRSAxisMapping=\"2,1\">EPSG:{code}</SRS>\n");
    }
    x += &format!(
        "  <GeoTransform> {:.16e}, {:.16e}, {:.16e}, {:.16e}, {:.16e}, {:.16e}</GeoTransform>\n",
        t[0], t[1], t[2], t[3], t[4], t[5]
    );
    x += "  <VRTRasterBand dataType=\"Float32\" band=\"1\">\n";
    if let Some(nd) = nodata {
        x += &format!("    <NoDataValue>{nd}</NoDataValue>\n");
    }
    x += "    <ColorInterp>Gray</ColorInterp>\n";
    for (name, relative, src, dst) in sources {
        x += "    <ComplexSource>\n";
        x += &format!(
            "      <SourceFilename relativeToVRT=\"{}\">{}</SourceFilename>\n",
            u8::from(*relative),
            esc(name)
        );
        x += "      <SourceBand>1</SourceBand>\n";
        x += &format!(
            "      <SrcRect xOff=\"{}\" yOff=\"{}\" xSize=\"{}\" ySize=\"{}\" />\n",
            src[0], src[1], src[2], src[3]
        );
        x += &format!(
            "      <DstRect xOff=\"{}\" yOff=\"{}\" xSize=\"{}\" ySize=\"{}\" />\n",
            dst[0], dst[1], dst[2], dst[3]
        );
        if let Some(nd) = nodata {
            x += &format!("      <NODATA>{nd}</NODATA>\n");
        }
        x += "    </ComplexSource>\n";
    }
    x += "  </VRTRasterBand>\n</VRTDataset>\n";
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    const GDAL: &str = r#"<VRTDataset rasterXSize="2401" rasterYSize="1201">
  <SRS dataAxisToSRSAxisMapping="2,1">GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AXIS["Latitude",NORTH],AXIS["Longitude",EAST],AUTHORITY["EPSG","4326"]]</SRS>
  <GeoTransform> -7.0000416666666666e+01,  8.3333333333333339e-04,  0.0000000000000000e+00, -3.1999583333333334e+01,  0.0000000000000000e+00, -8.3333333333333339e-04</GeoTransform>
  <VRTRasterBand dataType="Int16" band="1">
    <NoDataValue>-32768</NoDataValue>
    <ColorInterp>Gray</ColorInterp>
    <ComplexSource>
      <SourceFilename relativeToVRT="1">S33W070.hgt</SourceFilename>
      <SourceBand>1</SourceBand>
      <SourceProperties RasterXSize="1201" RasterYSize="1201" DataType="Int16" BlockXSize="1201" BlockYSize="1" />
      <SrcRect xOff="0" yOff="0" xSize="1201" ySize="1201" />
      <DstRect xOff="0" yOff="0" xSize="1201" ySize="1201" />
      <NODATA>-32768</NODATA>
    </ComplexSource>
    <SimpleSource resampling="bilinear">
      <SourceFilename relativeToVRT="0">/data/S33W069.hgt</SourceFilename>
      <SourceBand>1</SourceBand>
      <SrcRect xOff="0" yOff="0" xSize="1201" ySize="1201" />
      <DstRect xOff="1200" yOff="0" xSize="1201" ySize="1201" />
    </SimpleSource>
  </VRTRasterBand>
</VRTDataset>"#;

    #[test]
    fn reads_what_gdalbuildvrt_writes() {
        let v = parse(Path::new("/tiles/m.vrt"), GDAL).unwrap();
        assert_eq!((v.width, v.height), (2401, 1201));
        assert_eq!(v.crs.as_ref().and_then(|c| c.epsg()), Some(4326));
        assert_eq!(v.nodata, Some(-32768.0));
        assert_eq!(v.sources.len(), 2);
        assert_eq!(v.sources[0].path, Path::new("/tiles/S33W070.hgt"));
        assert_eq!(v.sources[0].nodata, Some(-32768.0));
        assert_eq!(v.sources[1].path, Path::new("/data/S33W069.hgt"));
        assert_eq!(v.sources[1].dst_rect, Some([1200.0, 0.0, 1201.0, 1201.0]));
        assert!(v.sources[1].bilinear && !v.sources[0].bilinear);
        assert_eq!(v.sources[1].nodata, None);
        assert!((v.transform.0[1] - 1.0 / 1200.0).abs() < 1e-15);
    }

    #[test]
    fn round_trips_its_own_writer() {
        let t = GeoTransform::north_up(500_000.0, 4_000_000.0, 30.0, 30.0);
        let x = to_xml(
            20,
            10,
            &t,
            Some(32611),
            Some(-9999.0),
            &[("a&b.tif".into(), true, [0, 0, 10, 10], [0, 0, 10, 10])],
        );
        let v = parse(Path::new("d/m.vrt"), &x).unwrap();
        assert_eq!(v.transform, t);
        assert_eq!(v.crs.and_then(|c| c.epsg()), Some(32611));
        assert_eq!(v.sources[0].path, Path::new("d/a&b.tif"));
    }

    #[test]
    fn refuses_what_it_cannot_read() {
        let p = Path::new("x.vrt");
        for (bad, why) in [
            ("<notvrt/>", "root element"),
            ("<VRTDataset rasterXSize=\"2\"/>", "rasterYSize"),
            ("<VRTDataset", "XML"),
            (
                "<VRTDataset rasterXSize=\"2\" rasterYSize=\"2\"><GeoTransform>1,2,3</GeoTransform></VRTDataset>",
                "6",
            ),
            (
                "<VRTDataset rasterXSize=\"2\" rasterYSize=\"2\"><GeoTransform>0,1,0,0,0,-1</GeoTransform><VRTRasterBand band=\"1\"/></VRTDataset>",
                "no SimpleSource",
            ),
            (
                "<VRTDataset rasterXSize=\"2\" rasterYSize=\"2\"><GeoTransform>0,1,0,0,0,-1</GeoTransform><VRTRasterBand band=\"1\"><KernelFilteredSource/></VRTRasterBand></VRTDataset>",
                "not supported",
            ),
        ] {
            let e = parse(p, bad).unwrap_err().to_string();
            assert!(e.contains(why) && e.contains("x.vrt"), "{bad}: {e}");
        }
    }
}
