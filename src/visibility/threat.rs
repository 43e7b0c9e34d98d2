//! Threats (radars, observers) as the user gives them, and placed in a workspace.

use serde::Serialize;

use super::{MAX_THREATS, VisibilityError};
use crate::terrain::Terrain;

/// Default eye height of a threat above the ground (m).
pub const DEFAULT_HEIGHT_AGL_M: f64 = 10.0;
/// Default range of a threat (km).
pub const DEFAULT_RANGE_KM: f64 = 30.0;
/// Largest accepted range (km): beyond this the flat workspace frame is meaningless anyway.
pub const MAX_RANGE_KM: f64 = 1000.0;
/// Largest accepted eye height above ground (m).
pub const MAX_HEIGHT_AGL_M: f64 = 20_000.0;

/// A threat in geographic coordinates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Threat {
    /// Name for reports (default `T1`, `T2`, … in the order given).
    pub name: String,
    /// WGS 84 latitude (degrees).
    pub lat: f64,
    /// WGS 84 longitude (degrees).
    pub lon: f64,
    /// Eye (antenna) height above the terrain (m).
    pub height_agl_m: f64,
    /// Horizontal range (m); nothing farther is seen.
    pub range_m: f64,
    /// Weight of this threat's exposure in the objective (≥ 0; default 1).
    pub weight: f64,
}

/// A threat placed in a workspace.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Site {
    /// Name for reports.
    pub name: String,
    /// Workspace x (m).
    pub x: f64,
    /// Workspace y (m).
    pub y: f64,
    /// Terrain elevation at the site (m).
    pub ground_m: f64,
    /// Eye altitude MSL (m) = ground + height above ground.
    pub eye_m: f64,
    /// Horizontal range (m).
    pub range_m: f64,
    /// Objective weight.
    pub weight: f64,
}

fn num(s: &str, what: &str, spec: &str) -> Result<f64, VisibilityError> {
    let v: f64 = s.trim().parse().map_err(|_| {
        VisibilityError::InvalidThreat(format!("'{spec}': {what} '{}' is not a number", s.trim()))
    })?;
    if !v.is_finite() {
        return Err(VisibilityError::InvalidThreat(format!(
            "'{spec}': {what} must be finite"
        )));
    }
    Ok(v)
}

impl Threat {
    /// A threat at `lat, lon` with the default height (10 m) and range (30 km), weight 1.
    pub fn new(name: impl Into<String>, lat: f64, lon: f64) -> Self {
        Self {
            name: name.into(),
            lat,
            lon,
            height_agl_m: DEFAULT_HEIGHT_AGL_M,
            range_m: DEFAULT_RANGE_KM * 1000.0,
            weight: 1.0,
        }
    }

    /// Parses `LAT,LON[,HEIGHT_AGL_M[,RANGE_KM]]` (the `--threat` flag).
    pub fn parse(spec: &str, name: impl Into<String>) -> Result<Self, VisibilityError> {
        let parts: Vec<&str> = spec.split(',').collect();
        if !(2..=4).contains(&parts.len()) {
            return Err(VisibilityError::InvalidThreat(format!(
                "'{spec}': expected LAT,LON[,HEIGHT_AGL_M[,RANGE_KM]]"
            )));
        }
        let mut t = Threat::new(
            name,
            num(parts[0], "latitude", spec)?,
            num(parts[1], "longitude", spec)?,
        );
        if let Some(h) = parts.get(2) {
            t.height_agl_m = num(h, "height above ground", spec)?;
        }
        if let Some(r) = parts.get(3) {
            t.range_m = num(r, "range (km)", spec)? * 1000.0;
        }
        t.validate()?;
        Ok(t)
    }

    /// Checks coordinates, height, range and weight.
    pub fn validate(&self) -> Result<(), VisibilityError> {
        let bad = |m: String| {
            Err(VisibilityError::InvalidThreat(format!(
                "'{}': {m}",
                self.name
            )))
        };
        if !(self.lat.is_finite() && (-90.0..=90.0).contains(&self.lat)) {
            return bad(format!("latitude {} is not in [-90, 90]", self.lat));
        }
        if !(self.lon.is_finite() && (-180.0..=180.0).contains(&self.lon)) {
            return bad(format!("longitude {} is not in [-180, 180]", self.lon));
        }
        if !(self.height_agl_m.is_finite() && (0.0..=MAX_HEIGHT_AGL_M).contains(&self.height_agl_m))
        {
            return bad(format!(
                "height above ground {} m is not in [0, {MAX_HEIGHT_AGL_M}] m",
                self.height_agl_m
            ));
        }
        if !(self.range_m.is_finite()
            && self.range_m > 0.0
            && self.range_m <= MAX_RANGE_KM * 1000.0)
        {
            return bad(format!(
                "range {} km is not in (0, {MAX_RANGE_KM}] km",
                self.range_m / 1000.0
            ));
        }
        if !(self.weight.is_finite() && self.weight >= 0.0) {
            return bad(format!("weight {} must be finite and >= 0", self.weight));
        }
        Ok(())
    }

    /// Reads threats from a GeoJSON FeatureCollection (or a single Feature) of `Point`s
    /// `[lon, lat]`. Properties (all optional): `height_agl_m` (default 10), `range_km`
    /// (default 30), `name` (default `T<n>` counting from `first_index`), `weight` (default 1).
    pub fn from_geojson(text: &str, first_index: usize) -> Result<Vec<Threat>, VisibilityError> {
        let bad = |m: String| VisibilityError::InvalidThreat(m);
        let doc: serde_json::Value =
            serde_json::from_str(text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
        let features: Vec<&serde_json::Value> = match doc["type"].as_str() {
            Some("FeatureCollection") => doc["features"]
                .as_array()
                .ok_or_else(|| bad("FeatureCollection without a 'features' array".into()))?
                .iter()
                .collect(),
            Some("Feature") => vec![&doc],
            other => {
                return Err(bad(format!(
                    "expected a GeoJSON FeatureCollection or Feature, got type {other:?}"
                )));
            }
        };
        if features.len() > MAX_THREATS {
            return Err(bad(format!(
                "{} threats given; at most {MAX_THREATS} are supported",
                features.len()
            )));
        }
        let mut out = Vec::with_capacity(features.len());
        for (i, f) in features.iter().enumerate() {
            let g = &f["geometry"];
            if g["type"].as_str() != Some("Point") {
                return Err(bad(format!(
                    "feature {i}: geometry must be a Point, got {:?}",
                    g["type"].as_str()
                )));
            }
            let c = g["coordinates"]
                .as_array()
                .filter(|c| c.len() >= 2)
                .ok_or_else(|| bad(format!("feature {i}: Point needs [lon, lat]")))?;
            let (Some(lon), Some(lat)) = (c[0].as_f64(), c[1].as_f64()) else {
                return Err(bad(format!("feature {i}: coordinates must be numbers")));
            };
            let p = &f["properties"];
            let name = p["name"]
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| format!("T{}", first_index + i + 1));
            let mut t = Threat::new(name, lat, lon);
            let field = |key: &str| -> Result<Option<f64>, VisibilityError> {
                match &p[key] {
                    serde_json::Value::Null => Ok(None),
                    v => v
                        .as_f64()
                        .map(Some)
                        .ok_or_else(|| bad(format!("feature {i}: '{key}' must be a number"))),
                }
            };
            if let Some(h) = field("height_agl_m")? {
                t.height_agl_m = h;
            }
            if let Some(r) = field("range_km")? {
                t.range_m = r * 1000.0;
            }
            if let Some(w) = field("weight")? {
                t.weight = w;
            }
            t.validate()?;
            out.push(t);
        }
        Ok(out)
    }

    /// Places the threat in `terrain`: errors when it is off the map or over nodata.
    pub fn site(&self, terrain: &Terrain) -> Result<Site, VisibilityError> {
        self.validate()?;
        let place = |reason: String| VisibilityError::Placement {
            name: self.name.clone(),
            reason,
        };
        let (x, y) = terrain
            .from_latlon(self.lat, self.lon)
            .map_err(|e| place(format!("cannot be projected: {e}")))?;
        Site::new(
            terrain,
            &self.name,
            x,
            y,
            self.height_agl_m,
            self.range_m,
            self.weight,
        )
        .map_err(|e| match e {
            VisibilityError::Placement { reason, .. } => {
                place(format!("at {:.5}, {:.5} {reason}", self.lat, self.lon))
            }
            e => e,
        })
    }
}

impl Site {
    /// A site at workspace `(x, y)`, `height_agl_m` above the terrain there.
    pub fn new(
        terrain: &Terrain,
        name: &str,
        x: f64,
        y: f64,
        height_agl_m: f64,
        range_m: f64,
        weight: f64,
    ) -> Result<Site, VisibilityError> {
        let place = |reason: String| VisibilityError::Placement {
            name: name.to_string(),
            reason,
        };
        if !(x.is_finite() && y.is_finite() && terrain.contains(x, y)) {
            let (w, h) = terrain.extent();
            return Err(place(format!(
                "is off the map ({x:.0} m, {y:.0} m; the workspace is {w:.0} m x {h:.0} m)"
            )));
        }
        let ground = terrain
            .elevation_at(x, y)
            .ok_or_else(|| place("is over a nodata area".into()))?;
        Self::on_ground(name, (x, y), ground, height_agl_m, range_m, weight)
    }

    /// A site at `(x, y)` over terrain at `ground` (m), once its height, range and weight are
    /// checked ([`Threat::validate`]); the placement is the caller's to check.
    pub(crate) fn on_ground(
        name: &str,
        (x, y): (f64, f64),
        ground: f64,
        height_agl_m: f64,
        range_m: f64,
        weight: f64,
    ) -> Result<Site, VisibilityError> {
        let t = Threat {
            name: name.to_string(),
            lat: 0.0,
            lon: 0.0,
            height_agl_m,
            range_m,
            weight,
        };
        t.validate()?;
        Ok(Site {
            name: name.to_string(),
            x,
            y,
            ground_m: ground,
            eye_m: ground + height_agl_m,
            range_m,
            weight,
        })
    }

    /// Horizontal distance (m) from the site to `(x, y)`.
    #[inline]
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        (x - self.x).hypot(y - self.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_flag_forms_and_errors() {
        let t = Threat::parse("-32.8,-69.9", "T1").unwrap();
        assert_eq!((t.height_agl_m, t.range_m), (10.0, 30_000.0));
        let t = Threat::parse("-32.8,-69.9,25,12.5", "T1").unwrap();
        assert_eq!((t.height_agl_m, t.range_m), (25.0, 12_500.0));
        for bad in [
            "1",
            "1,2,3,4,5",
            "x,2",
            "95,2",
            "1,2,-5",
            "1,2,10,0",
            "1,2,10,nan",
        ] {
            assert!(Threat::parse(bad, "T").is_err(), "{bad}");
        }
    }

    #[test]
    fn geojson_threats() {
        let text = r#"{"type":"FeatureCollection","features":[
            {"type":"Feature","geometry":{"type":"Point","coordinates":[-69.9,-32.8]},
             "properties":{"name":"ridge radar","height_agl_m":20,"range_km":40,"weight":2}},
            {"type":"Feature","geometry":{"type":"Point","coordinates":[-69.8,-32.7]},"properties":{}}]}"#;
        let v = Threat::from_geojson(text, 1).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].name, "ridge radar");
        assert_eq!(
            (v[0].height_agl_m, v[0].range_m, v[0].weight),
            (20.0, 40_000.0, 2.0)
        );
        assert_eq!(v[1].name, "T3");
        assert!(Threat::from_geojson("{}", 0).is_err());
        let line =
            r#"{"type":"Feature","geometry":{"type":"LineString","coordinates":[[0,0],[1,1]]}}"#;
        assert!(Threat::from_geojson(line, 0).is_err());
        let bad_h = r#"{"type":"Feature","geometry":{"type":"Point","coordinates":[0,0]},"properties":{"height_agl_m":"high"}}"#;
        assert!(Threat::from_geojson(bad_h, 0).is_err());
    }

    #[test]
    fn placement_errors() {
        let t = Terrain::from_fn(10, 10, 100.0, "p", |_, _| 5.0).unwrap();
        assert!(Site::new(&t, "a", 500.0, 500.0, 10.0, 1000.0, 1.0).is_ok());
        let e = Site::new(&t, "a", -5.0, 500.0, 10.0, 1000.0, 1.0).unwrap_err();
        assert!(e.to_string().contains("off the map"), "{e}");
    }
}
