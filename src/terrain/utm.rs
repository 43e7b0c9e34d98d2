//! WGS 84 Universal Transverse Mercator, forward and inverse, in closed form.
//!
//! # Method
//! Krüger's series for the transverse Mercator projection, carried to sixth order in the third
//! flattening `n`, as given by Karney, *Transverse Mercator with an accuracy of a few
//! nanometers*, J. Geodesy 85 (2011) 475–485, eqs. (7)–(11), (35), (36):
//!
//! - forward: geodetic latitude φ → conformal latitude via τ' = τ√(1+σ²) − σ√(1+τ²) with
//!   τ = tan φ and σ = sinh(e·atanh(e·τ/√(1+τ²))); then the Gauss–Schreiber coordinates
//!   (ξ', η') and the α-series give (ξ, η); `x = k0·A·η`, `y = k0·A·ξ`;
//! - inverse: the β-series recovers (ξ', η') from (ξ, η); τ is solved from τ' by Newton's method
//!   (Karney eqs. 19–21), which converges to machine precision in at most three steps from the
//!   start value τ = τ' (the loop is capped at six).
//!
//! Within the UTM zone (|λ − λ0| ≤ 3°, and far beyond) the series error is below 5 nm, so the
//! result agrees with PROJ's `etmerc` (Poder/Engsager, same order) to well under a millimetre.
//!
//! # Conventions
//! Degrees at the interface; easting/northing in metres with the UTM false easting of 500 km and
//! a false northing of 10 000 km in the southern hemisphere; scale `k0 = 0.9996`. Zones are the
//! standard 6° zones from longitude (no Norway/Svalbard exceptions), hemisphere chosen by the
//! caller (the centre latitude of the area of interest).
//!
//! # Areas beyond one zone (issue 11, item 4)
//! The same series with any central meridian and scale is a *custom* transverse Mercator
//! ([`Utm::centred`], PROJ `+proj=tmerc +lat_0=0 +lon_0=… +k=… +x_0=500000 +y_0=…` on WGS 84).
//! [`Utm::for_area`] picks the projection of a workspace: the UTM zone of the area's centre when
//! its point scale stays within [`MAX_SCALE_ERROR`] of 1 over the whole area (every area inside
//! one zone, and a little beyond it away from the equator), otherwise a transverse Mercator on
//! the area's middle meridian with the central scale that splits the error evenly
//! (`k0 = 2 / (1 + k_max)`, where `k_max` is the largest scale over the area at `k0 = 1`): within
//! 0.1 % up to about ±400 km from that meridian, whatever the length north–south. The Krüger
//! series keeps its nanometre accuracy far beyond that (Karney 2011, fig. 1).

use std::f64::consts::PI;

/// WGS 84 semi-major axis (m).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS 84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM central scale factor.
pub const UTM_K0: f64 = 0.9996;
/// UTM false easting (m).
pub const FALSE_EASTING_M: f64 = 500_000.0;
/// UTM false northing in the southern hemisphere (m).
pub const FALSE_NORTHING_SOUTH_M: f64 = 10_000_000.0;

/// The UTM zone (1..=60) whose 6° band contains `lon_deg` (any longitude, wrapped).
pub fn zone_for_lon(lon_deg: f64) -> u8 {
    let l = (lon_deg + 180.0).rem_euclid(360.0);
    ((l / 6.0).floor() as i64).clamp(0, 59) as u8 + 1
}

/// Central meridian (degrees) of UTM zone `zone`.
pub fn central_meridian_deg(zone: u8) -> f64 {
    f64::from(zone) * 6.0 - 183.0
}

/// Largest relative departure of the point scale from 1 accepted over a workspace built from a
/// geographic (or reprojected) DEM: 0.1 % (issue 11, item 4).
pub const MAX_SCALE_ERROR: f64 = 1e-3;

/// What [`Utm::for_area`] chose for an area, with the scale errors behind the choice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaProjection {
    /// The workspace projection.
    pub projection: Utm,
    /// Largest `|k − 1|` of `projection` over the area.
    pub scale_error: f64,
    /// The UTM zone of the area's centre.
    pub zone: Utm,
    /// Largest `|k − 1|` of `zone` over the area.
    pub zone_scale_error: f64,
}

/// A transverse Mercator projection on WGS 84 — a UTM zone and hemisphere, or a custom central
/// meridian and scale ([`Utm::centred`]) — with its series coefficients precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Utm {
    /// Zone 1..=60, or 0 for a custom central meridian.
    zone: u8,
    north: bool,
    lon0_deg: f64,
    lon0_rad: f64,
    k0: f64,
    e: f64,
    e2m: f64,
    k0a: f64,
    alpha: [f64; 6],
    beta: [f64; 6],
}

impl Utm {
    /// UTM zone `zone` (1..=60), northern (`north = true`) or southern hemisphere.
    /// Returns `None` for a zone outside 1..=60.
    pub fn new(zone: u8, north: bool) -> Option<Self> {
        if !(1..=60).contains(&zone) {
            return None;
        }
        Some(Self::series(
            zone,
            north,
            central_meridian_deg(zone),
            UTM_K0,
        ))
    }

    /// A custom transverse Mercator: central meridian `lon0_deg`, central scale `k0`, the UTM
    /// false easting (500 km) and, unless `north`, the UTM false northing (10 000 km). Returns
    /// `None` for a non-finite meridian or a scale outside (0.9, 1.1).
    pub fn centred(lon0_deg: f64, k0: f64, north: bool) -> Option<Self> {
        if !(lon0_deg.is_finite() && k0 > 0.9 && k0 < 1.1) {
            return None;
        }
        let lon0 = (lon0_deg + 180.0).rem_euclid(360.0) - 180.0;
        Some(Self::series(0, north, lon0, k0))
    }

    fn series(zone: u8, north: bool, lon0_deg: f64, k0: f64) -> Self {
        let f = WGS84_F;
        let n = f / (2.0 - f);
        let e2 = f * (2.0 - f);
        let (n2, n3) = (n * n, n * n * n);
        let (n4, n5, n6) = (n2 * n2, n2 * n3, n3 * n3);
        // Rectifying radius A (Karney eq. 14).
        let a_rect = WGS84_A / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
        // Karney eq. (35).
        let alpha = [
            n / 2.0 - 2.0 / 3.0 * n2 + 5.0 / 16.0 * n3 + 41.0 / 180.0 * n4 - 127.0 / 288.0 * n5
                + 7891.0 / 37800.0 * n6,
            13.0 / 48.0 * n2 - 3.0 / 5.0 * n3 + 557.0 / 1440.0 * n4 + 281.0 / 630.0 * n5
                - 1_983_433.0 / 1_935_360.0 * n6,
            61.0 / 240.0 * n3 - 103.0 / 140.0 * n4
                + 15061.0 / 26880.0 * n5
                + 167_603.0 / 181_440.0 * n6,
            49561.0 / 161_280.0 * n4 - 179.0 / 168.0 * n5 + 6_601_661.0 / 7_257_600.0 * n6,
            34729.0 / 80640.0 * n5 - 3_418_889.0 / 1_995_840.0 * n6,
            212_378_941.0 / 319_334_400.0 * n6,
        ];
        // Karney eq. (36).
        let beta = [
            n / 2.0 - 2.0 / 3.0 * n2 + 37.0 / 96.0 * n3 - 1.0 / 360.0 * n4 - 81.0 / 512.0 * n5
                + 96199.0 / 604_800.0 * n6,
            n2 / 48.0 + n3 / 15.0 - 437.0 / 1440.0 * n4 + 46.0 / 105.0 * n5
                - 1_118_711.0 / 3_870_720.0 * n6,
            17.0 / 480.0 * n3 - 37.0 / 840.0 * n4 - 209.0 / 4480.0 * n5 + 5569.0 / 90720.0 * n6,
            4397.0 / 161_280.0 * n4 - 11.0 / 504.0 * n5 - 830_251.0 / 7_257_600.0 * n6,
            4583.0 / 161_280.0 * n5 - 108_847.0 / 3_991_680.0 * n6,
            20_648_693.0 / 638_668_800.0 * n6,
        ];
        Self {
            zone,
            north,
            lon0_deg,
            lon0_rad: lon0_deg.to_radians(),
            k0,
            e: e2.sqrt(),
            e2m: 1.0 - e2,
            k0a: k0 * a_rect,
            alpha,
            beta,
        }
    }

    /// The projection of a workspace over the lon/lat points `area` (its outline, densely
    /// sampled) around `centre` (lon, lat): the UTM zone of the centre when its point scale stays
    /// within [`MAX_SCALE_ERROR`] of 1 at every point, else a transverse Mercator on the middle
    /// meridian of `area` (rounded to 0.01°) with `k0 = 2 / (1 + k_max)` (rounded to 10⁻⁶), see
    /// the [module docs](self).
    pub fn for_area(area: &[(f64, f64)], centre: (f64, f64)) -> AreaProjection {
        let (clon, clat) = centre;
        let utm = Self::for_lonlat(clon, clat);
        let worst = |p: &Self| {
            area.iter()
                .chain(std::iter::once(&centre))
                .map(|&(lo, la)| (p.scale(lo, la) - 1.0).abs())
                .fold(0.0f64, f64::max)
        };
        let e_utm = worst(&utm);
        let choice = |projection: Self, scale_error: f64| AreaProjection {
            projection,
            scale_error,
            zone: utm,
            zone_scale_error: e_utm,
        };
        if e_utm <= MAX_SCALE_ERROR {
            return choice(utm, e_utm);
        }
        // The middle meridian of the area's longitudes, taken relative to the centre's (so an
        // area across the antimeridian works).
        let rel = |lo: f64| (lo - clon + 180.0).rem_euclid(360.0) - 180.0;
        let (lo_min, lo_max) = area.iter().fold((0.0f64, 0.0f64), |(a, b), &(lo, _)| {
            (a.min(rel(lo)), b.max(rel(lo)))
        });
        let lon0 = ((clon + (lo_min + lo_max) / 2.0) * 100.0).round() / 100.0;
        let unit = Self::centred(lon0, 1.0, clat >= 0.0).expect("finite meridian, unit scale");
        let k_max = area
            .iter()
            .map(|&(lo, la)| unit.scale(lo, la))
            .fold(1.0f64, f64::max);
        let k0 = ((2.0 / (1.0 + k_max)) * 1e6).round() / 1e6;
        let tm = Self::centred(lon0, k0.max(0.9 + 1e-6), clat >= 0.0).unwrap_or(unit);
        let e_tm = worst(&tm);
        if e_tm < e_utm {
            choice(tm, e_tm)
        } else {
            choice(utm, e_utm)
        }
    }

    /// The point scale `k` at (lon, lat) degrees: projected metres per metre on the ellipsoid
    /// (the projection is conformal, so one direction gives it), from a 10⁻⁶ rad step in
    /// longitude.
    pub fn scale(&self, lon_deg: f64, lat_deg: f64) -> f64 {
        let d = 1e-6f64;
        let (e0, n0) = self.forward(lon_deg, lat_deg);
        let (e1, n1) = self.forward(lon_deg + d.to_degrees(), lat_deg);
        let (_, nr) = radii_of_curvature(lat_deg);
        (e1 - e0).hypot(n1 - n0) / (d * nr * lat_deg.to_radians().cos())
    }

    /// True for a UTM zone, false for a custom central meridian.
    pub fn is_utm(&self) -> bool {
        self.zone != 0
    }

    /// The central scale factor `k0`.
    pub fn k0(&self) -> f64 {
        self.k0
    }

    /// The false northing (m): 0 north, 10 000 km south.
    pub fn false_northing_m(&self) -> f64 {
        if self.north {
            0.0
        } else {
            FALSE_NORTHING_SOUTH_M
        }
    }

    /// The CRS of this projection: the EPSG code of a UTM zone, or
    /// [`Crs::transverse_mercator`](crate::grid::Crs::transverse_mercator) for a custom one.
    pub fn crs(&self) -> Result<crate::grid::Crs, crate::grid::CrsError> {
        if self.is_utm() {
            crate::grid::Crs::utm(self.zone, self.north)
        } else {
            crate::grid::Crs::transverse_mercator(
                self.central_meridian_deg(),
                self.k0,
                self.false_northing_m(),
            )
        }
    }

    /// The projection behind `crs`: a UTM EPSG code, or a PROJ string of a transverse Mercator
    /// on WGS 84 with latitude of origin 0, metres and a false easting of 500 km, as
    /// [`Crs::transverse_mercator`](crate::grid::Crs::transverse_mercator) writes (false
    /// northing 0 or 10 000 km). `None` for anything else (those go through proj4rs).
    pub fn from_crs(crs: &crate::grid::Crs) -> Option<Self> {
        if let Some(code) = crs.epsg() {
            return Self::from_epsg(code);
        }
        let mut proj = None;
        let (mut lat0, mut lon0, mut k0, mut x0, mut y0) = (0.0, 0.0, 1.0, 0.0, 0.0);
        let mut wgs84 = false;
        for tok in crs.proj4().split_whitespace() {
            let (k, v) = tok.split_once('=').unwrap_or((tok, ""));
            let num = || v.parse::<f64>().ok();
            match k {
                "+proj" => proj = Some(v),
                "+lat_0" => lat0 = num()?,
                "+lon_0" => lon0 = num()?,
                "+k" | "+k_0" => k0 = num()?,
                "+x_0" => x0 = num()?,
                "+y_0" => y0 = num()?,
                "+datum" | "+ellps" if v == "WGS84" => wgs84 = true,
                "+datum" | "+ellps" | "+towgs84" | "+a" | "+b" | "+rf" | "+f" | "+R" => {
                    return None;
                }
                "+units" if v != "m" => return None,
                "+to_meter" | "+axis" | "+pm" => return None,
                _ => {}
            }
        }
        let north = y0 == 0.0;
        let ok = proj == Some("tmerc")
            && wgs84
            && lat0 == 0.0
            && x0 == FALSE_EASTING_M
            && (north || y0 == FALSE_NORTHING_SOUTH_M);
        if !ok {
            return None;
        }
        Self::centred(lon0, k0, north)
    }

    /// The zone containing `lon_deg`, hemisphere from `lat_deg` (north when `lat_deg >= 0`).
    pub fn for_lonlat(lon_deg: f64, lat_deg: f64) -> Self {
        Self::new(zone_for_lon(lon_deg), lat_deg >= 0.0).expect("zone_for_lon is in 1..=60")
    }

    /// The zone number (1..=60), 0 for a custom central meridian.
    pub fn zone(&self) -> u8 {
        self.zone
    }

    /// True for the northern hemisphere variant.
    pub fn is_north(&self) -> bool {
        self.north
    }

    /// The EPSG code (326zz north, 327zz south); `None` for a custom central meridian.
    pub fn epsg(&self) -> Option<u32> {
        let base = if self.north { 32600 } else { 32700 };
        self.is_utm().then(|| base + u32::from(self.zone))
    }

    /// The UTM variant behind an EPSG code 32601..=32660 or 32701..=32760.
    pub fn from_epsg(code: u32) -> Option<Self> {
        match code {
            32601..=32660 => Self::new((code - 32600) as u8, true),
            32701..=32760 => Self::new((code - 32700) as u8, false),
            _ => None,
        }
    }

    /// Central meridian in degrees.
    pub fn central_meridian_deg(&self) -> f64 {
        self.lon0_deg
    }

    /// Longitude/latitude (degrees) to easting/northing (metres).
    pub fn forward(&self, lon_deg: f64, lat_deg: f64) -> (f64, f64) {
        let lam = wrap_pi(lon_deg.to_radians() - self.lon0_rad);
        let phi = lat_deg.to_radians();
        let tau = phi.tan();
        let (taup, _) = self.taupf(tau);
        let (sl, cl) = lam.sin_cos();
        let xip = taup.atan2(cl);
        let etap = (sl / taup.hypot(cl)).asinh();
        let mut xi = xip;
        let mut eta = etap;
        for (j, a) in self.alpha.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            let (s, c) = (k * xip).sin_cos();
            xi += a * s * (k * etap).cosh();
            eta += a * c * (k * etap).sinh();
        }
        let e = FALSE_EASTING_M + self.k0a * eta;
        let n = self.k0a * xi
            + if self.north {
                0.0
            } else {
                FALSE_NORTHING_SOUTH_M
            };
        (e, n)
    }

    /// Easting/northing (metres) to longitude/latitude (degrees).
    pub fn inverse(&self, easting: f64, northing: f64) -> (f64, f64) {
        let y = northing
            - if self.north {
                0.0
            } else {
                FALSE_NORTHING_SOUTH_M
            };
        let xi = y / self.k0a;
        let eta = (easting - FALSE_EASTING_M) / self.k0a;
        let mut xip = xi;
        let mut etap = eta;
        for (j, b) in self.beta.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            let (s, c) = (k * xi).sin_cos();
            xip -= b * s * (k * eta).cosh();
            etap -= b * c * (k * eta).sinh();
        }
        let (sx, cx) = xip.sin_cos();
        let she = etap.sinh();
        let taup = sx / she.hypot(cx);
        let lam = she.atan2(cx);
        let tau = self.tauf(taup);
        let lat = tau.atan().to_degrees();
        let lon = wrap_pi(lam + self.lon0_rad).to_degrees();
        (lon, lat)
    }

    /// τ' from τ, and the intermediate σ (Karney eqs. 7–9).
    #[inline]
    fn taupf(&self, tau: f64) -> (f64, f64) {
        let tau1 = tau.hypot(1.0);
        let sig = (self.e * (self.e * tau / tau1).atanh()).sinh();
        (tau * sig.hypot(1.0) - sig * tau1, sig)
    }

    /// τ from τ' by Newton's method (Karney eqs. 19–21).
    #[inline]
    fn tauf(&self, taup: f64) -> f64 {
        let mut tau = taup;
        for _ in 0..6 {
            let (taupa, _) = self.taupf(tau);
            let dtau = (taup - taupa) * (1.0 + self.e2m * tau * tau)
                / (self.e2m * tau.hypot(1.0) * taupa.hypot(1.0));
            tau += dtau;
            if dtau.abs() <= 1e-15 * tau.abs().max(1.0) {
                break;
            }
        }
        tau
    }
}

/// Wraps an angle in radians into (−π, π].
#[inline]
fn wrap_pi(a: f64) -> f64 {
    if (-PI..=PI).contains(&a) {
        a
    } else {
        let w = (a + PI).rem_euclid(2.0 * PI) - PI;
        if w == -PI { PI } else { w }
    }
}

/// Meridional and prime-vertical radii of curvature `(M, N)` in metres at `lat_deg` (WGS 84).
pub fn radii_of_curvature(lat_deg: f64) -> (f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let s = lat_deg.to_radians().sin();
    let w2 = 1.0 - e2 * s * s;
    let n = WGS84_A / w2.sqrt();
    (n * (1.0 - e2) / w2, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Crs;

    #[test]
    fn zones() {
        assert_eq!(zone_for_lon(-180.0), 1);
        assert_eq!(zone_for_lon(-69.5), 19);
        assert_eq!(zone_for_lon(3.0), 31);
        assert_eq!(zone_for_lon(76.4), 43);
        assert_eq!(zone_for_lon(179.999), 60);
        assert_eq!(zone_for_lon(180.0), 1);
        assert_eq!(central_meridian_deg(19), -69.0);
        assert!(Utm::new(0, true).is_none() && Utm::new(61, true).is_none());
        assert_eq!(Utm::for_lonlat(-69.5, -32.5).epsg(), Some(32719));
        assert_eq!(Utm::from_epsg(32643), Utm::new(43, true));
    }

    #[test]
    fn agrees_with_proj4rs_to_a_millimetre() {
        let cases = [
            (19u8, false, -69.5, -32.5),
            (19, false, -70.0, -33.0),
            (19, false, -66.01, -0.2),
            (43, true, 76.4, 35.75),
            (43, true, 72.1, 70.3),
            (31, true, 3.0, 0.0),
            (31, true, 5.9, 83.0),
            (32, true, 11.2, 46.8),
            (13, true, -105.5, 40.1),
            (59, false, 171.0, -79.0),
        ];
        for (zone, north, lon, lat) in cases {
            let utm = Utm::new(zone, north).unwrap();
            let crs = Crs::utm(zone, north).unwrap();
            let (e, n) = utm.forward(lon, lat);
            let (pe, pn) = crs.from_lonlat(lon, lat).unwrap();
            assert!(
                (e - pe).abs() < 1e-3 && (n - pn).abs() < 1e-3,
                "forward {zone}{north} {lon},{lat}: {e},{n} vs proj {pe},{pn}"
            );
            let (lo, la) = utm.inverse(e, n);
            assert!(
                (lo - lon).abs() < 1e-10 && (la - lat).abs() < 1e-10,
                "round trip {lon},{lat} -> {lo},{la}"
            );
            // Inverse against proj4rs on an off-grid point.
            let (e2, n2) = (e + 1234.5, n - 2345.25);
            let (lo2, la2) = utm.inverse(e2, n2);
            let (plo, pla) = crs.to_lonlat(e2, n2).unwrap();
            let (m, nn) = radii_of_curvature(la2);
            let de = (lo2 - plo).to_radians() * nn * la2.to_radians().cos();
            let dn = (la2 - pla).to_radians() * m;
            assert!(
                de.abs() < 1e-3 && dn.abs() < 1e-3,
                "inverse {e2},{n2}: {de} {dn} m"
            );
        }
    }

    #[test]
    fn known_values() {
        // The central meridian on the equator maps to the false origin.
        let u = Utm::new(31, true).unwrap();
        let (e, n) = u.forward(3.0, 0.0);
        assert!((e - 500_000.0).abs() < 1e-9 && n.abs() < 1e-9);
        // Scale on the central meridian is k0: a short meridian arc at the equator measures
        // k0 * M(0) per radian.
        let (_, n1) = u.forward(3.0, 0.001);
        let (m0, _) = radii_of_curvature(0.0005);
        let expect = UTM_K0 * m0 * 0.001f64.to_radians();
        assert!((n1 - expect).abs() < 1e-6, "{n1} {expect}");
        let s = Utm::new(19, false).unwrap();
        let (_, ns) = s.forward(-69.0, 0.0);
        assert!((ns - 10_000_000.0).abs() < 1e-6);
    }

    /// Outline of a lon/lat box, `k` points per edge.
    fn box_outline(w: f64, s: f64, e: f64, n: f64, k: usize) -> Vec<(f64, f64)> {
        let mut v = Vec::new();
        for i in 0..=k {
            let t = i as f64 / k as f64;
            v.extend([
                (w + t * (e - w), s),
                (w + t * (e - w), n),
                (w, s + t * (n - s)),
                (e, s + t * (n - s)),
            ]);
        }
        v
    }

    #[test]
    fn an_area_inside_a_zone_keeps_its_utm_zone() {
        // A 1° tile in zone 19 and one at 57° N reaching a hair past the zone 32 edge (N57E011).
        let a = Utm::for_area(&box_outline(-70.0, -33.0, -69.0, -32.0, 8), (-69.5, -32.5));
        assert_eq!(a.projection.epsg(), Some(32719));
        assert_eq!(a.projection, a.zone);
        assert!(a.scale_error <= MAX_SCALE_ERROR, "{}", a.scale_error);
        let a = Utm::for_area(
            &box_outline(10.9996, 56.9996, 12.0004, 58.0004, 8),
            (11.5, 57.5),
        );
        assert_eq!(a.projection.epsg(), Some(32632));
    }

    #[test]
    fn an_area_across_zones_gets_a_centred_transverse_mercator_true_to_a_tenth_of_a_percent() {
        use geographiclib_rs::{Geodesic, InverseGeodesic};
        // 4°E..8°E at 44–46°N (zones 31 and 32; 320 km east-west) and 3°E..9.5°E at the
        // equator (720 km).
        for (w, s, e, n) in [(4.0, 44.0, 8.0, 46.0), (3.0, -1.0, 9.5, 1.0)] {
            let centre = ((w + e) / 2.0, (s + n) / 2.0);
            let area = box_outline(w, s, e, n, 16);
            let chosen = Utm::for_area(&area, centre);
            let (tm, err) = (chosen.projection, chosen.scale_error);
            assert!(!tm.is_utm() && tm.epsg().is_none());
            assert!((tm.central_meridian_deg() - centre.0).abs() < 0.006);
            assert!(
                tm.k0() < 1.0 && err <= MAX_SCALE_ERROR,
                "k0 {} err {err}",
                tm.k0()
            );
            // The old choice, the zone of the centre, is off by more than 0.1 % at an edge.
            let zone = Utm::for_lonlat(centre.0, centre.1);
            assert_eq!(chosen.zone, zone);
            let zone_err = area
                .iter()
                .map(|&(lo, la)| (zone.scale(lo, la) - 1.0).abs())
                .fold(0.0f64, f64::max);
            assert!(chosen.zone_scale_error >= zone_err);
            assert!(zone_err > MAX_SCALE_ERROR, "{zone_err}");
            // Plane distances against geodesic distances (Karney's algorithm), for chords from
            // 1 to 400 km anywhere in the area.
            let g = Geodesic::wgs84();
            let mut state = 12345u64;
            let mut rnd = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            for _ in 0..500 {
                let a = (w + rnd() * (e - w), s + rnd() * (n - s));
                let b = (w + rnd() * (e - w), s + rnd() * (n - s));
                let geo: f64 = g.inverse(a.1, a.0, b.1, b.0);
                if geo < 1000.0 {
                    continue;
                }
                let (pa, pb) = (tm.forward(a.0, a.1), tm.forward(b.0, b.1));
                let plane = (pb.0 - pa.0).hypot(pb.1 - pa.1);
                assert!(
                    (plane / geo - 1.0).abs() <= MAX_SCALE_ERROR,
                    "{a:?} -> {b:?}: plane {plane} geodesic {geo}"
                );
            }
        }
    }

    #[test]
    fn a_custom_transverse_mercator_round_trips_through_its_crs() {
        for (lon0, k0, north) in [
            (6.0, 0.99985, true),
            (-69.37, 0.999912, false),
            (179.5, 1.0, true),
        ] {
            let tm = Utm::centred(lon0, k0, north).unwrap();
            let crs = tm.crs().unwrap();
            assert!(crs.epsg().is_none() && !crs.is_geographic());
            assert!(crs.wkt().unwrap().contains("Transverse_Mercator"));
            assert_eq!(Utm::from_crs(&crs), Some(tm), "{}", crs.proj4());
            // Forward and inverse agree, and proj4rs reads the same CRS near the meridian.
            let (lon, lat) = (lon0 + 0.7, if north { 45.3 } else { -33.1 });
            let (x, y) = tm.forward(lon, lat);
            let (lo, la) = tm.inverse(x, y);
            let dlon = (lo - lon + 180.0).rem_euclid(360.0) - 180.0;
            assert!(dlon.abs() < 1e-9 && (la - lat).abs() < 1e-9, "{lo} {la}");
            let (px, py) = crs.from_lonlat(lon, lat).unwrap();
            assert!(
                (px - x).abs() < 0.01 && (py - y).abs() < 0.01,
                "{px},{py} vs {x},{y}"
            );
        }
        assert!(Utm::centred(f64::NAN, 1.0, true).is_none());
        assert!(Utm::centred(0.0, 1.5, true).is_none());
        // Other transverse Mercators are left to proj4rs.
        for other in [
            "+proj=tmerc +lat_0=49 +lon_0=-2 +k=0.9996012717 +x_0=400000 +y_0=-100000 +ellps=airy +units=m",
            "+proj=tmerc +lat_0=0 +lon_0=9 +k=1 +x_0=500000 +y_0=0 +datum=WGS84 +units=us-ft",
        ] {
            let crs = crate::grid::Crs::parse(other).unwrap();
            assert!(Utm::from_crs(&crs).is_none(), "{other}");
        }
    }
}
