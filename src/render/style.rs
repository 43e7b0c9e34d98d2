//! The shared look of every picture: [`Theme`] (colours, font sizes, margins, line widths, sun)
//! and the render error type.

use super::colormap::{ColorRamp, PLANNER_PALETTE};
use super::image::Rgb;

/// Colours, text sizes, margins and line widths shared by the map, the 3D view and the
/// profile, so all pictures of a run look alike.
#[derive(Debug, Clone, PartialEq)]
pub struct Theme {
    /// Page background.
    pub background: Rgb,
    /// Main text colour.
    pub text: Rgb,
    /// Secondary text colour (subtitles, tick labels).
    pub muted_text: Rgb,
    /// Frames, axes and ticks.
    pub frame: Rgb,
    /// Light grid lines.
    pub grid: Rgb,
    /// Fill of legend boxes.
    pub panel: Rgb,
    /// Opacity of legend boxes over a picture.
    pub panel_alpha: f64,
    /// Title font size (em, pixels).
    pub title_size: f64,
    /// Label font size (legend entries, axis titles, subtitles).
    pub label_size: f64,
    /// Tick-label font size.
    pub tick_size: f64,
    /// Outer margin in pixels.
    pub margin_px: usize,
    /// Route line width in pixels.
    pub route_width_px: f64,
    /// Colour of the thin halo under route lines (contrast on any terrain).
    pub route_halo: Rgb,
    /// Valley lines and cells.
    pub valley: Rgb,
    /// Opacity of valley lines on the map (thin and translucent so routes dominate).
    pub valley_alpha: f64,
    /// Via-points.
    pub via: Rgb,
    /// Threats (positions and their danger circles).
    pub threat: Rgb,
    /// No-fly zones given by the mission (polygons).
    pub no_fly_zone: Rgb,
    /// Graticule lines.
    pub graticule: Rgb,
    /// Start marker fill.
    pub start: Rgb,
    /// Goal marker fill.
    pub goal: Rgb,
    /// No-fly (nodata) areas.
    pub no_fly: Rgb,
    /// Elevation colour ramp, stretched over the workspace's elevation range.
    pub ramp: ColorRamp,
    /// Route colours, one per planner, in order.
    pub palette: Vec<Rgb>,
    /// Sun azimuth for hillshading (compass degrees).
    pub sun_azimuth_deg: f64,
    /// Sun altitude for hillshading (degrees above the horizon).
    pub sun_altitude_deg: f64,
    /// How strongly relief shading modulates the ramp, in [0, 1].
    pub relief_strength: f64,
}

impl Default for Theme {
    fn default() -> Self {
        Self {
            background: [255, 255, 255],
            text: [28, 28, 32],
            muted_text: [85, 85, 92],
            frame: [70, 70, 78],
            grid: [226, 226, 230],
            panel: [255, 255, 255],
            panel_alpha: 0.9,
            title_size: 19.0,
            label_size: 13.0,
            tick_size: 11.0,
            margin_px: 24,
            route_width_px: 3.5,
            route_halo: [255, 255, 255],
            valley: [30, 90, 200],
            valley_alpha: 0.35,
            via: [255, 255, 255],
            threat: [200, 20, 60],
            no_fly_zone: [200, 30, 30],
            graticule: [255, 255, 255],
            start: [40, 200, 80],
            goal: [255, 205, 0],
            no_fly: [205, 205, 212],
            ramp: ColorRamp::terrain(),
            palette: PLANNER_PALETTE.to_vec(),
            sun_azimuth_deg: 315.0,
            sun_altitude_deg: 45.0,
            relief_strength: 0.9,
        }
    }
}

impl Theme {
    /// The colour of the `i`-th route (cycles through the palette).
    pub fn route_color(&self, i: usize) -> Rgb {
        if self.palette.is_empty() {
            self.text
        } else {
            self.palette[i % self.palette.len()]
        }
    }

    /// Checks sizes and ranges.
    pub fn validate(&self) -> Result<(), RenderError> {
        for (name, v) in [
            ("title_size", self.title_size),
            ("label_size", self.label_size),
            ("tick_size", self.tick_size),
            ("route_width_px", self.route_width_px),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 128.0) {
                return Err(RenderError::InvalidParameter(format!(
                    "theme.{name} must be in (0, 128], got {v}"
                )));
            }
        }
        if !(self.sun_altitude_deg.is_finite()
            && self.sun_altitude_deg > 0.0
            && self.sun_altitude_deg <= 90.0)
        {
            return Err(RenderError::InvalidParameter(format!(
                "theme.sun_altitude_deg must be in (0, 90], got {}",
                self.sun_altitude_deg
            )));
        }
        if !self.sun_azimuth_deg.is_finite() {
            return Err(RenderError::InvalidParameter(format!(
                "theme.sun_azimuth_deg must be finite, got {}",
                self.sun_azimuth_deg
            )));
        }
        if !(0.0..=1.0).contains(&self.relief_strength) {
            return Err(RenderError::InvalidParameter(format!(
                "theme.relief_strength must be in [0, 1], got {}",
                self.relief_strength
            )));
        }
        if !(0.0..=1.0).contains(&self.valley_alpha) {
            return Err(RenderError::InvalidParameter(format!(
                "theme.valley_alpha must be in [0, 1], got {}",
                self.valley_alpha
            )));
        }
        if !(0.0..=1.0).contains(&self.panel_alpha) {
            return Err(RenderError::InvalidParameter(format!(
                "theme.panel_alpha must be in [0, 1], got {}",
                self.panel_alpha
            )));
        }
        if self.margin_px > 500 {
            return Err(RenderError::InvalidParameter(format!(
                "theme.margin_px must be at most 500, got {}",
                self.margin_px
            )));
        }
        Ok(())
    }
}

/// Why a picture could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// A style parameter is out of range.
    #[error("invalid render parameter: {0}")]
    InvalidParameter(String),
    /// A picture that needs routes got none.
    #[error("no routes to draw: {0}")]
    NoRoutes(String),
    /// A route has no samples.
    #[error("route '{0}' has no samples")]
    EmptyRoute(String),
    /// A picture could not be written.
    #[error("{path}: cannot write the picture: {reason}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The OS error.
        reason: String,
    },
}

/// Checks what the map and the 3D view draw: a valley map of the terrain's size, finite start
/// and goal, routes with finite samples.
pub(crate) fn check_scene(scene: &super::Scene<'_>) -> Result<(), RenderError> {
    let terrain = scene.terrain;
    if let Some(v) = scene.valleys
        && (v.mask().width() != terrain.width() || v.mask().height() != terrain.height())
    {
        return Err(RenderError::InvalidParameter(format!(
            "valley map is {}x{} cells but the terrain is {}x{}",
            v.mask().width(),
            v.mask().height(),
            terrain.width(),
            terrain.height()
        )));
    }
    for (p, what) in [(scene.start, "start"), (scene.goal, "goal")] {
        if !(p.0.is_finite() && p.1.is_finite()) {
            return Err(RenderError::InvalidParameter(format!(
                "{what} position must be finite, got {p:?}"
            )));
        }
    }
    for (name, r) in scene.routes {
        if r.samples.iter().any(|p| {
            !(p.x.is_finite()
                && p.y.is_finite()
                && p.z.is_finite()
                && p.s.is_finite()
                && p.terrain.is_finite())
        }) {
            return Err(RenderError::InvalidParameter(format!(
                "route '{name}' has samples with non-finite position, altitude, terrain or distance"
            )));
        }
    }
    if !(scene.safety_margin_m.is_finite() && scene.safety_margin_m >= 0.0) {
        return Err(RenderError::InvalidParameter(format!(
            "safety margin must be a non-negative number of metres, got {}",
            scene.safety_margin_m
        )));
    }
    Ok(())
}

/// Checks a requested picture size.
pub(crate) fn check_size(what: &str, w: usize, h: usize) -> Result<(), RenderError> {
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(RenderError::InvalidParameter(format!(
            "{what} must be between 64 and 8192 pixels on each side, got {w} x {h}"
        )));
    }
    Ok(())
}
