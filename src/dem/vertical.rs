//! Vertical units and datum of a DEM (issue 10, item 3).
//!
//! Elevations inside thalweg are metres. A DEM in feet read as metres flies a mission 3.3 times
//! too high above its own ground truth (1.1 km on a 500 m ridge), so the unit is read from the
//! file wherever the format can state it, converted, and reported; where the file states none
//! it is *assumed* metres and said so ([`UnitSource::Assumed`]), and the user can override it
//! (`--z-unit`, [`super::OpenOptions::z_unit`]).
//!
//! Where the unit is read:
//! - **GeoTIFF**: the band unit in GDAL's metadata tag (TIFFTAG_GDAL_METADATA, 42112:
//!   `<Item ... role="unittype">ft</Item>`, as `gdal_edit.py -units` writes it), else
//!   `VerticalUnitsGeoKey` (4099, an EPSG unit code: 9001 metre, 9002 foot, 9003 US survey foot)
//!   in the GeoKey directory. `VerticalCSTypeGeoKey` (4096) names the vertical datum.
//! - **ESRI ASCII grid**: the `.prj` beside it: the `UNIT` of a `VERT_CS`/`VERTCRS` section, or
//!   an ESRI-style `Zunits` line.
//! - **SRTM `.hgt`**: metres above the EGM96 geoid by definition.
//! - **`.npz`**: nothing is stated (assumed metres).

use std::path::Path;

use serde::Serialize;

use super::DemFormat;

/// A vertical unit thalweg converts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZUnit {
    /// Metre.
    Metre,
    /// International foot, 0.3048 m.
    Foot,
    /// US survey foot, 1200/3937 m.
    UsSurveyFoot,
}

impl ZUnit {
    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            ZUnit::Metre => 1.0,
            ZUnit::Foot => 0.3048,
            ZUnit::UsSurveyFoot => 1200.0 / 3937.0,
        }
    }

    /// The short name used on the command line (`m`, `ft`, `us-ft`).
    pub fn short(self) -> &'static str {
        match self {
            ZUnit::Metre => "m",
            ZUnit::Foot => "ft",
            ZUnit::UsSurveyFoot => "us-ft",
        }
    }

    /// Parses a unit name as files and users write it (case-insensitive): `m`, `metre`,
    /// `meter`, `metres`; `ft`, `foot`, `feet`, `international foot`; `us-ft`, `ftUS`,
    /// `US survey foot`, `Foot_US`, `US_survey_foot`. `None` for anything else.
    pub fn parse(s: &str) -> Option<ZUnit> {
        let k: String = s
            .trim()
            .to_ascii_lowercase()
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .collect();
        match k.as_str() {
            "m" | "metre" | "meter" | "metres" | "meters" => Some(ZUnit::Metre),
            "ft" | "foot" | "feet" | "internationalfoot" | "footinternational" | "intlfoot" => {
                Some(ZUnit::Foot)
            }
            "usft" | "ftus" | "ussurveyfoot" | "footus" | "usfoot" | "surveyfoot"
            | "ussurveyfeet" | "footussurvey" => Some(ZUnit::UsSurveyFoot),
            _ => None,
        }
    }

    /// The unit of an EPSG unit-of-measure code (9001 metre, 9002 foot, 9003 US survey foot).
    pub fn from_epsg(code: u16) -> Option<ZUnit> {
        match code {
            9001 => Some(ZUnit::Metre),
            9002 => Some(ZUnit::Foot),
            9003 => Some(ZUnit::UsSurveyFoot),
            _ => None,
        }
    }
}

impl std::fmt::Display for ZUnit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ZUnit::Metre => "metre",
            ZUnit::Foot => "foot (0.3048 m)",
            ZUnit::UsSurveyFoot => "US survey foot (1200/3937 m)",
        })
    }
}

/// Where the vertical unit applied came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum UnitSource {
    /// Stated by the file (or implied by its format); `what` says where.
    File {
        /// Which tag, key or line stated it.
        what: String,
    },
    /// Named by the user (`--z-unit`).
    User,
    /// The file states no unit (or one thalweg does not know): metres assumed.
    Assumed {
        /// Why, in words.
        reason: String,
    },
}

/// The vertical unit and datum of an opened DEM.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Vertical {
    /// The unit the stored values were in (they are converted to metres on reading).
    pub unit: ZUnit,
    /// Where that came from.
    pub source: UnitSource,
    /// What the file itself declares, verbatim, when anything.
    pub declared: Option<String>,
    /// The vertical datum named by the file, when any (e.g. `"EGM96 height (EPSG:5773)"`).
    pub datum: Option<String>,
}

impl Vertical {
    /// A warning for the user when the unit was assumed, else `None`.
    pub fn warning(&self) -> Option<String> {
        match &self.source {
            UnitSource::Assumed { reason } => Some(format!(
                "vertical unit: {reason}; metres assumed (name the unit with --z-unit m|ft|us-ft)"
            )),
            _ => None,
        }
    }
}

/// What a file states: `(unit with where, verbatim declaration, datum)`.
#[derive(Debug, Default)]
pub(crate) struct Declared {
    pub unit: Option<(ZUnit, String)>,
    pub verbatim: Option<String>,
    pub datum: Option<String>,
}

/// Reads what `path` (already read successfully as `format`) states about its vertical unit and
/// datum. Unreadable metadata states nothing.
pub(crate) fn probe(path: &Path, format: DemFormat) -> Declared {
    match format {
        DemFormat::GeoTiff => probe_tiff(path).unwrap_or_default(),
        DemFormat::EsriAscii => probe_prj(&path.with_extension("prj")),
        DemFormat::Hgt => Declared {
            unit: Some((ZUnit::Metre, "SRTM .hgt format (metres)".into())),
            verbatim: None,
            datum: Some("EGM96 geoid (SRTM .hgt)".into()),
        },
        DemFormat::Npz | DemFormat::Memory => Declared::default(),
    }
}

/// The text between `role="unittype">` and `<` in GDAL's metadata XML.
fn gdal_unittype(xml: &str) -> Option<String> {
    for item in xml.split("<Item").skip(1) {
        let (attrs, rest) = item.split_once('>')?;
        let a = attrs.to_ascii_lowercase();
        if a.contains("role=\"unittype\"") || a.contains("name=\"unittype\"") {
            let value = rest.split('<').next().unwrap_or("").trim();
            if !value.is_empty() {
                return Some(value.to_string());
            }
        }
    }
    None
}

fn vertical_datum_name(code: u16) -> String {
    let name = match code {
        5773 => "EGM96 height",
        3855 => "EGM2008 height",
        5798 => "EGM84 height",
        5703 => "NAVD88 height",
        5702 => "NGVD29 height",
        5714 => "mean sea level height",
        5783 => "DHHN92 height",
        7837 => "DHHN2016 height",
        5728 => "LN02 height",
        5729 => "LHN95 height",
        _ => "vertical CRS",
    };
    format!("{name} (EPSG:{code})")
}

fn probe_tiff(path: &Path) -> Option<Declared> {
    use tiff::decoder::Decoder;
    use tiff::tags::Tag;
    let file = std::fs::File::open(path).ok()?;
    let mut dec = Decoder::new(std::io::BufReader::new(file)).ok()?;
    let mut out = Declared::default();
    if let Ok(Some(v)) = dec.find_tag(Tag::Unknown(42112))
        && let Ok(xml) = v.into_string()
        && let Some(u) = gdal_unittype(&xml)
    {
        out.unit = ZUnit::parse(&u).map(|z| (z, format!("GDAL band unit '{u}'")));
        out.verbatim = Some(u);
    }
    if let Ok(Some(v)) = dec.find_tag(Tag::GeoKeyDirectoryTag)
        && let Ok(keys) = v.into_u16_vec()
        && keys.len() >= 4
    {
        let n = usize::from(keys[3]).min((keys.len() - 4) / 4);
        for k in 0..n {
            let e = &keys[4 + 4 * k..8 + 4 * k];
            // Only keys stored inline (location 0) carry their value in the entry.
            if e[1] != 0 {
                continue;
            }
            match e[0] {
                4099 if out.unit.is_none() => {
                    out.unit = ZUnit::from_epsg(e[3])
                        .map(|z| (z, format!("GeoKey VerticalUnits = {}", e[3])));
                    if out.verbatim.is_none() {
                        out.verbatim = Some(format!("VerticalUnitsGeoKey {}", e[3]));
                    }
                }
                4096 if e[3] != 0 && e[3] != 32767 => {
                    out.datum = Some(vertical_datum_name(e[3]));
                }
                _ => {}
            }
        }
    }
    Some(out)
}

/// The `UNIT["name", ...]` right after `VERT_CS[`/`VERTCRS[`/`VERTICALCRS[` in a WKT, or an
/// ESRI `Zunits` line.
fn probe_prj(prj: &Path) -> Declared {
    let Ok(text) = std::fs::read_to_string(prj) else {
        return Declared::default();
    };
    let mut out = Declared::default();
    let upper = text.to_ascii_uppercase();
    for key in ["VERT_CS[", "VERTCRS[", "VERTICALCRS["] {
        if let Some(i) = upper.find(key) {
            let sect = &text[i..];
            let name = sect
                .split_once('"')
                .and_then(|(_, r)| r.split_once('"'))
                .map(|(n, _)| n.to_string());
            if let Some(n) = name {
                out.datum = Some(n);
            }
            let su = sect.to_ascii_uppercase();
            for ukey in ["LENGTHUNIT[", "UNIT["] {
                if let Some(j) = su.find(ukey) {
                    let u = sect[j..]
                        .split_once('"')
                        .and_then(|(_, r)| r.split_once('"'))
                        .map(|(n, _)| n.to_string());
                    if let Some(u) = u {
                        out.unit =
                            ZUnit::parse(&u).map(|z| (z, format!(".prj vertical unit '{u}'")));
                        out.verbatim = Some(u);
                    }
                    break;
                }
            }
            return out;
        }
    }
    for line in text.lines() {
        let l = line.trim();
        if l.to_ascii_lowercase().starts_with("zunits") {
            let v = l[6..].trim().to_string();
            if v.eq_ignore_ascii_case("no") {
                break;
            }
            out.unit = ZUnit::parse(&v).map(|z| (z, format!(".prj Zunits '{v}'")));
            out.verbatim = Some(v);
            break;
        }
    }
    out
}

/// The vertical report for what the file declares and the user's override.
pub(crate) fn resolve(declared: &Declared, user: Option<ZUnit>) -> Vertical {
    let (unit, source) = match (user, &declared.unit, &declared.verbatim) {
        (Some(u), _, _) => (u, UnitSource::User),
        (None, Some((u, what)), _) => (*u, UnitSource::File { what: what.clone() }),
        (None, None, Some(v)) => (
            ZUnit::Metre,
            UnitSource::Assumed {
                reason: format!("the file declares '{v}', which thalweg does not know"),
            },
        ),
        (None, None, None) => (
            ZUnit::Metre,
            UnitSource::Assumed {
                reason: "the file does not state it".into(),
            },
        ),
    };
    Vertical {
        unit,
        source,
        declared: declared.verbatim.clone(),
        datum: declared.datum.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_names() {
        assert_eq!(ZUnit::parse("ft"), Some(ZUnit::Foot));
        assert_eq!(ZUnit::parse("US survey foot"), Some(ZUnit::UsSurveyFoot));
        assert_eq!(ZUnit::parse("Foot_US"), Some(ZUnit::UsSurveyFoot));
        assert_eq!(ZUnit::parse("ftUS"), Some(ZUnit::UsSurveyFoot));
        assert_eq!(ZUnit::parse("metre"), Some(ZUnit::Metre));
        assert_eq!(ZUnit::parse("furlong"), None);
        assert!((ZUnit::UsSurveyFoot.metres() - 0.304_800_609_6).abs() < 1e-9);
    }

    #[test]
    fn gdal_metadata_unit() {
        let xml = "<GDALMetadata>\n  <Item name=\"STATISTICS_MEAN\" sample=\"0\">3</Item>\n  \
                   <Item sample=\"0\" role=\"unittype\">ft</Item>\n</GDALMetadata>";
        assert_eq!(gdal_unittype(xml).as_deref(), Some("ft"));
        assert_eq!(gdal_unittype("<GDALMetadata></GDALMetadata>"), None);
    }

    #[test]
    fn resolve_states_assumptions() {
        let v = resolve(&Declared::default(), None);
        assert_eq!(v.unit, ZUnit::Metre);
        assert!(v.warning().unwrap().contains("does not state"));
        let d = Declared {
            unit: None,
            verbatim: Some("cubit".into()),
            datum: None,
        };
        assert!(resolve(&d, None).warning().unwrap().contains("cubit"));
        assert_eq!(resolve(&d, Some(ZUnit::Foot)).unit, ZUnit::Foot);
        assert!(resolve(&d, Some(ZUnit::Foot)).warning().is_none());
    }
}
