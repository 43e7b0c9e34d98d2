//! Colour ramps for elevation and a qualitative palette for planners.
//!
//! # Method
//! A [`ColorRamp`] is a piecewise-linear interpolation between colour stops at positions in
//! [0, 1], interpolated in linear-light RGB (sRGB decoded with the 2.2 power law) so blends do
//! not darken in the middle. [`ColorRamp::terrain`] is a hypsometric tint in the tradition of
//! atlas relief maps (greens for lowlands through yellow-tan and brown to grey rock and snow);
//! the map and the 3D view stretch it over the workspace's elevation range.
//! [`PLANNER_PALETTE`] holds saturated colours chosen to stand out against that ramp and against
//! the red valley points (blue, orange, purple, cyan, black, yellow, ...).
//!
//! Shading: [`shade`] multiplies a colour by a relief factor from a hillshade value, so flat
//! ground keeps the ramp colour and slopes facing away from the sun darken.

use super::image::Rgb;

/// A piecewise-linear colour ramp over [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct ColorRamp {
    stops: Vec<(f64, Rgb)>,
}

/// Errors from building a ramp.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ColorRampError {
    /// Fewer than two stops.
    #[error("a colour ramp needs at least two stops, got {0}")]
    TooFewStops(usize),
    /// Positions must increase from 0 to 1.
    #[error("colour-ramp stop positions must increase from 0 to 1, got {0:?}")]
    BadPositions(Vec<f64>),
}

#[inline]
fn to_linear(c: u8) -> f64 {
    (f64::from(c) / 255.0).powf(2.2)
}

#[inline]
fn to_srgb(v: f64) -> u8 {
    (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8
}

impl ColorRamp {
    /// A ramp from `(position, colour)` stops; positions must increase from 0.0 to 1.0.
    pub fn new(stops: Vec<(f64, Rgb)>) -> Result<Self, ColorRampError> {
        if stops.len() < 2 {
            return Err(ColorRampError::TooFewStops(stops.len()));
        }
        let pos: Vec<f64> = stops.iter().map(|s| s.0).collect();
        let ok = pos[0] == 0.0
            && pos[pos.len() - 1] == 1.0
            && pos.windows(2).all(|w| w[1] > w[0])
            && pos.iter().all(|p| p.is_finite());
        if !ok {
            return Err(ColorRampError::BadPositions(pos));
        }
        Ok(Self { stops })
    }

    /// The hypsometric terrain ramp (lowland green → yellow-tan → brown → grey → snow).
    pub fn terrain() -> Self {
        Self {
            stops: vec![
                (0.00, [46, 112, 72]),
                (0.12, [88, 150, 84]),
                (0.30, [170, 190, 112]),
                (0.48, [226, 206, 140]),
                (0.64, [196, 150, 98]),
                (0.80, [150, 110, 84]),
                (0.92, [176, 168, 162]),
                (1.00, [246, 246, 246]),
            ],
        }
    }

    /// The colour at `t` (clamped to [0, 1]; `NaN` gives the first stop).
    pub fn at(&self, t: f64) -> Rgb {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let i = self
            .stops
            .windows(2)
            .position(|w| t <= w[1].0)
            .unwrap_or(self.stops.len() - 2);
        let (p0, c0) = self.stops[i];
        let (p1, c1) = self.stops[i + 1];
        let f = ((t - p0) / (p1 - p0)).clamp(0.0, 1.0);
        let mut out = [0u8; 3];
        for k in 0..3 {
            out[k] = to_srgb(to_linear(c0[k]) * (1.0 - f) + to_linear(c1[k]) * f);
        }
        out
    }

    /// A lookup table of `n` colours evenly spaced over [0, 1] (fast repeated queries).
    pub fn table(&self, n: usize) -> Vec<Rgb> {
        let n = n.max(2);
        (0..n).map(|i| self.at(i as f64 / (n - 1) as f64)).collect()
    }
}

/// Qualitative colours for planners' routes, in order of use.
pub const PLANNER_PALETTE: [Rgb; 8] = [
    [24, 72, 230],  // blue
    [245, 130, 0],  // orange
    [150, 40, 190], // purple
    [0, 190, 225],  // cyan
    [25, 25, 25],   // near-black
    [250, 220, 0],  // yellow
    [236, 64, 170], // pink
    [120, 80, 30],  // dark brown
];

/// The palette colour for the `i`-th route (cycles).
pub fn planner_color(i: usize) -> Rgb {
    PLANNER_PALETTE[i % PLANNER_PALETTE.len()]
}

/// Linear mix of `a` and `b` (`t = 0` gives `a`).
pub fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    let mut out = [0u8; 3];
    for k in 0..3 {
        out[k] = round_u8(f64::from(a[k]) * (1.0 - t) + f64::from(b[k]) * t);
    }
    out
}

/// `v` rounded half up and clamped to 0–255 (`NaN` gives 0). Same result as
/// `v.round().clamp(0.0, 255.0) as u8` for every value that matters here, without the libm
/// `round` call that dominated the per-pixel colour work.
#[inline]
pub fn round_u8(v: f64) -> u8 {
    // `as u8` saturates (and maps NaN to 0); adding 0.5 then truncating rounds half up.
    (v + 0.5) as u8
}

/// Scales `c` by `factor` (clamped to the 0–255 range).
pub fn scale(c: Rgb, factor: f64) -> Rgb {
    let mut out = [0u8; 3];
    for k in 0..3 {
        out[k] = round_u8(f64::from(c[k]) * factor);
    }
    out
}

/// Relief shading of `c` by a hillshade value `h` in [0, 1]: `flat` is the hillshade of level
/// ground (the cosine of the sun's zenith angle) and `strength` in [0, 1] how much relief shows.
/// Level ground keeps `c`; slopes lit more brightly than level ground are tinted towards white.
pub fn shade(c: Rgb, h: f64, flat: f64, strength: f64) -> Rgb {
    if !h.is_finite() {
        return c;
    }
    let d = (h - flat) * strength;
    if d >= 0.0 {
        mix(c, [255, 255, 255], (d * 0.9).min(0.6))
    } else {
        scale(c, (1.0 + 1.1 * d).max(0.38))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_hits_stops_and_clamps() {
        let r = ColorRamp::new(vec![(0.0, [0, 0, 0]), (1.0, [255, 255, 255])]).unwrap();
        assert_eq!(r.at(0.0), [0, 0, 0]);
        assert_eq!(r.at(1.0), [255, 255, 255]);
        assert_eq!(r.at(7.0), [255, 255, 255]);
        assert_eq!(r.at(f64::NAN), [0, 0, 0]);
        let m = r.at(0.5);
        assert!(m[0] > 150 && m[0] < 220, "linear-light midpoint {m:?}");
        let t = ColorRamp::terrain();
        assert_eq!(t.at(0.0), [46, 112, 72]);
        assert_eq!(t.at(1.0), [246, 246, 246]);
        assert_eq!(t.table(10).len(), 10);
    }

    #[test]
    fn bad_ramps_are_rejected() {
        assert!(matches!(
            ColorRamp::new(vec![(0.0, [0, 0, 0])]),
            Err(ColorRampError::TooFewStops(1))
        ));
        assert!(matches!(
            ColorRamp::new(vec![(0.0, [0, 0, 0]), (0.5, [1, 1, 1])]),
            Err(ColorRampError::BadPositions(_))
        ));
    }

    #[test]
    fn palette_is_distinct_and_shading_is_monotone() {
        for i in 0..PLANNER_PALETTE.len() {
            for j in 0..i {
                assert_ne!(planner_color(i), planner_color(j));
            }
        }
        let c = [120, 160, 90];
        let flat = 0.7;
        assert_eq!(shade(c, flat, flat, 1.0), c);
        let dark = shade(c, 0.3, flat, 1.0);
        let light = shade(c, 0.95, flat, 1.0);
        assert!(dark[1] < c[1] && light[1] > c[1]);
    }
}
