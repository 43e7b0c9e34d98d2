//! The elevation profile: for each route, the terrain under it, the clearance band (terrain up
//! to terrain + safety margin) and the flight altitude, against distance along the route.
//!
//! # Method
//! One panel per route, stacked, sharing the distance axis (km) and the altitude axis (m MSL)
//! so routes compare at a glance. Terrain and altitude are read from the route's dense samples
//! ([`crate::plan::RouteSample::terrain`], `z`, `s`) and linearly interpolated per pixel column.
//! The terrain is filled with the same hypsometric ramp as the map (each pixel coloured by its own
//! elevation), the clearance band is a translucent fill bounded by a dashed minimum-safe-altitude
//! line, and the flight altitude is drawn in the planner's colour. Each panel is labelled with
//! the planner, the route length and its minimum and mean height above ground.
//!
//! Units: metres; distance axis in kilometres.

use super::colormap::scale;
use super::draw::{self, Stroke};
use super::image::{Image, Rgb};
use super::legend::{self, LegendItem, Symbol, format_number, nice_step, nice_ticks};
use super::style::{RenderError, Theme, check_size};
use super::text::{self, Anchor, TextStyle};
use crate::plan::{Route, RouteSample};

/// Options of the profile picture.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileStyle {
    /// The shared look.
    pub theme: Theme,
    /// Title; `None` gives "Elevation profile".
    pub title: Option<String>,
    /// Subtitle; `None` states the safety margin.
    pub subtitle: Option<String>,
    /// Picture width in pixels.
    pub width_px: usize,
    /// Height of each route's panel in pixels.
    pub panel_height_px: usize,
    /// Safety margin above the terrain (m): the top of the clearance band.
    pub safety_margin_m: f64,
    /// Elevation range `(low, high)` in metres the terrain colours are stretched over; pass the
    /// workspace's [`crate::terrain::Terrain::elevation_range`] so the colours match the map.
    /// `None` uses the range of the terrain under the routes.
    pub elevation_range: Option<(f64, f64)>,
}

impl Default for ProfileStyle {
    fn default() -> Self {
        Self {
            theme: Theme::default(),
            title: None,
            subtitle: None,
            width_px: 1200,
            panel_height_px: 230,
            safety_margin_m: 50.0,
            elevation_range: None,
        }
    }
}

impl ProfileStyle {
    /// Checks sizes, the margin and the theme.
    pub fn validate(&self) -> Result<(), RenderError> {
        self.theme.validate()?;
        check_size("the profile", self.width_px, self.panel_height_px.max(64))?;
        if !(80..=2000).contains(&self.panel_height_px) {
            return Err(RenderError::InvalidParameter(format!(
                "panel_height_px must be in [80, 2000], got {}",
                self.panel_height_px
            )));
        }
        if !(self.safety_margin_m.is_finite() && self.safety_margin_m >= 0.0) {
            return Err(RenderError::InvalidParameter(format!(
                "safety_margin_m must be a non-negative number of metres, got {}",
                self.safety_margin_m
            )));
        }
        if let Some((lo, hi)) = self.elevation_range
            && !(lo.is_finite() && hi.is_finite() && hi > lo)
        {
            return Err(RenderError::InvalidParameter(format!(
                "elevation_range must be finite with high > low, got ({lo}, {hi})"
            )));
        }
        Ok(())
    }
}

/// Linear interpolation of `(terrain, z)` at distance `s` along sorted samples.
fn sample_at(samples: &[RouteSample], s: f64) -> (f64, f64) {
    let i = samples.partition_point(|p| p.s < s);
    if i == 0 {
        return (samples[0].terrain, samples[0].z);
    }
    if i >= samples.len() {
        let l = samples[samples.len() - 1];
        return (l.terrain, l.z);
    }
    let (a, b) = (samples[i - 1], samples[i]);
    let t = if b.s > a.s {
        (s - a.s) / (b.s - a.s)
    } else {
        0.0
    };
    (
        a.terrain + t * (b.terrain - a.terrain),
        a.z + t * (b.z - a.z),
    )
}

const CLEARANCE: Rgb = [255, 120, 40];
const MSA: Rgb = [200, 60, 20];

/// Draws the elevation profiles of `routes`, one panel each.
pub fn render_profile(
    routes: &[(&str, &Route)],
    style: &ProfileStyle,
) -> Result<Image, RenderError> {
    style.validate()?;
    if routes.is_empty() {
        return Err(RenderError::NoRoutes(
            "an elevation profile needs at least one route".into(),
        ));
    }
    for (name, r) in routes {
        if r.samples.is_empty() {
            return Err(RenderError::EmptyRoute((*name).to_string()));
        }
        if r.samples
            .iter()
            .any(|p| !(p.s.is_finite() && p.z.is_finite() && p.terrain.is_finite()))
        {
            return Err(RenderError::InvalidParameter(format!(
                "route '{name}' has samples with non-finite distance, altitude or terrain"
            )));
        }
    }
    let theme = &style.theme;
    let margin = style.safety_margin_m;

    // Shared axes.
    let (mut zlo, mut zhi, mut smax) = (f64::MAX, f64::MIN, 0f64);
    for (_, r) in routes {
        for p in &r.samples {
            zlo = zlo.min(p.terrain).min(p.z);
            zhi = zhi.max(p.z).max(p.terrain + margin);
            smax = smax.max(p.s);
        }
    }
    // Headroom above the data for the panel label.
    let span = (zhi - zlo).max(10.0);
    let ph = style.panel_height_px as f64;
    let label_px = text::text_height(theme.label_scale) + 20.0;
    let ylo = zlo - 0.06 * span;
    let data_top = zhi + 0.04 * span;
    let yhi = data_top + (data_top - ylo) * label_px / (ph - label_px).max(1.0);
    let smax_km = (smax / 1000.0).max(1e-3);
    let ystep = nice_step(yhi - ylo, 5);
    let yticks = nice_ticks(ylo, yhi, 5);
    let xstep = nice_step(smax_km, 10);
    let xticks = nice_ticks(0.0, smax_km, 10);

    // Legend.
    let mut items = legend::route_items(routes, theme);
    items.push(LegendItem::new(
        "Terrain",
        Symbol::Patch {
            color: theme.ramp.at(0.35),
            alpha: 1.0,
        },
    ));
    items.push(LegendItem::new(
        format!("Clearance band ({margin:.0} m)"),
        Symbol::Patch {
            color: CLEARANCE,
            alpha: 0.35,
        },
    ));
    items.push(LegendItem::new(
        "Min. safe altitude",
        Symbol::Line {
            color: MSA,
            width_px: 1.5,
            dash: Some((6.0, 4.0)),
        },
    ));
    let (leg_w, leg_h) = legend::legend_size(&items, None, theme);

    // Layout.
    let m = theme.margin_px as f64;
    let header = legend::title_height(theme, true) as f64;
    let tick_w = yticks
        .iter()
        .map(|v| text::text_width(&format_number(*v, ystep), theme.tick_scale))
        .fold(0.0, f64::max);
    let axis_title_h = text::text_height(theme.label_scale);
    let px0 = m + axis_title_h + 10.0 + tick_w + 8.0;
    let pw = (style.width_px as f64 - px0 - 24.0 - leg_w as f64 - m).max(100.0);
    let gap = 14.0;
    let n = routes.len() as f64;
    let xaxis_h = text::text_height(theme.tick_scale) + axis_title_h + 26.0;
    let plots_h = n * ph + (n - 1.0) * gap;
    let height = (header + plots_h.max(leg_h as f64) + xaxis_h + m).ceil() as usize;
    let width = style.width_px;
    let mut img = Image::new(width, height, theme.background);

    let title = style
        .title
        .clone()
        .unwrap_or_else(|| "Elevation profile".to_string());
    let subtitle = style.subtitle.clone().unwrap_or_else(|| {
        format!(
            "Terrain under each route, flight altitude and the {margin:.0} m clearance band, against distance"
        )
    });
    legend::draw_title(&mut img, &title, Some(&subtitle), theme);

    let tick = TextStyle::new(theme.tick_scale, theme.muted_text);
    let lut = theme.ramp.table(1024);
    let (tlo, thi) = if let Some(r) = style.elevation_range {
        r
    } else {
        let mut lo = f64::MAX;
        let mut hi = f64::MIN;
        for (_, r) in routes {
            for p in &r.samples {
                lo = lo.min(p.terrain);
                hi = hi.max(p.terrain);
            }
        }
        (lo, hi.max(lo + 1e-9))
    };
    for (ri, (name, route)) in routes.iter().enumerate() {
        let py0 = header + ri as f64 * (ph + gap);
        let to_y = |z: f64| py0 + (yhi - z) / (yhi - ylo) * ph;
        let to_x = |s_m: f64| px0 + s_m / 1000.0 / smax_km * pw;
        let (xi, yi, wi, hi) = (
            px0.round() as i64,
            py0.round() as i64,
            pw.round() as i64,
            ph.round() as i64,
        );
        draw::fill_rect(&mut img, xi, yi, wi, hi, [250, 250, 252], 1.0);
        for &v in &yticks {
            let y = to_y(v).round() as i64;
            draw::fill_rect(&mut img, xi, y, wi, 1, theme.grid, 1.0);
            draw::fill_rect(&mut img, xi - 5, y, 5, 1, theme.frame, 1.0);
            text::draw_text(
                &mut img,
                px0 - 9.0,
                y as f64 + 0.5,
                &format_number(v, ystep),
                &tick,
                Anchor::MiddleRight,
            );
        }
        for &v in &xticks {
            let x = to_x(v * 1000.0).round() as i64;
            draw::fill_rect(&mut img, x, yi, 1, hi, theme.grid, 1.0);
        }
        let samples = &route.samples;
        let s_end = samples[samples.len() - 1].s;
        let col_end = to_x(s_end).ceil() as i64;
        let bottom = yi + hi;
        let mut terrain_line = Vec::new();
        let mut msa_line = Vec::new();
        let mut air_line = Vec::new();
        for x in xi..col_end.min(xi + wi) {
            let s = ((x as f64 + 0.5 - px0) / pw * smax_km * 1000.0).clamp(0.0, s_end);
            let (t, _) = sample_at(samples, s);
            let yt = to_y(t);
            let ym = to_y(t + margin);
            // Terrain: each pixel tinted by its own elevation, darkened with depth.
            for y in (yt.floor() as i64).max(yi)..bottom {
                let z = ylo + (py0 + ph - (y as f64 + 0.5)) / ph * (yhi - ylo);
                let tt = ((z - tlo) / (thi - tlo)).clamp(0.0, 1.0);
                let depth = ((y as f64 - yt) / ph).clamp(0.0, 1.0);
                let c = scale(lut[(tt * 1023.0).round() as usize], 1.0 - 0.35 * depth);
                let cover = (y as f64 + 1.0 - yt).clamp(0.0, 1.0);
                img.blend(x, y, c, cover);
            }
            // Clearance band.
            for y in (ym.floor() as i64).max(yi)..(yt.ceil() as i64).min(bottom) {
                let top = (y as f64 + 1.0 - ym).clamp(0.0, 1.0);
                let bot = (yt - y as f64).clamp(0.0, 1.0);
                img.blend(x, y, CLEARANCE, 0.35 * top.min(bot));
            }
        }
        for p in samples {
            terrain_line.push((to_x(p.s), to_y(p.terrain)));
            msa_line.push((to_x(p.s), to_y(p.terrain + margin)));
            air_line.push((to_x(p.s), to_y(p.z)));
        }
        draw::polyline(&mut img, &terrain_line, &Stroke::solid([92, 70, 50], 1.5));
        draw::polyline(
            &mut img,
            &msa_line,
            &Stroke::solid(MSA, 1.5).dashed(6.0, 4.0),
        );
        let color = theme.route_color(ri);
        draw::polyline(
            &mut img,
            &air_line,
            &Stroke::solid(theme.route_halo, theme.route_width_px + 2.0).with_alpha(0.85),
        );
        draw::polyline(
            &mut img,
            &air_line,
            &Stroke::solid(color, theme.route_width_px),
        );
        draw::rect_outline(&mut img, xi, yi, wi + 1, hi + 1, theme.frame);

        // Panel label.
        let agl_min = samples
            .iter()
            .map(|p| p.z - p.terrain)
            .fold(f64::MAX, f64::min);
        let agl_mean = samples.iter().map(|p| p.z - p.terrain).sum::<f64>() / samples.len() as f64;
        let label = format!(
            "{name}: {}, height above ground min {:.0} m, mean {:.0} m",
            legend::distance_label((s_end / 100.0).round() * 100.0),
            agl_min,
            agl_mean
        );
        text::draw_text(
            &mut img,
            px0 + 10.0,
            py0 + 8.0,
            &label,
            &TextStyle::new(theme.label_scale, scale(color, 0.8)).with_halo(theme.background, 2),
            Anchor::TopLeft,
        );
    }

    // Axes: x ticks under the last panel, titles.
    let ybot = header + plots_h;
    for &v in &xticks {
        let x = px0 + v / smax_km * pw;
        draw::fill_rect(
            &mut img,
            x.round() as i64,
            ybot.round() as i64 + 1,
            1,
            5,
            theme.frame,
            1.0,
        );
        text::draw_text(
            &mut img,
            x,
            ybot + 9.0,
            &format_number(v, xstep),
            &tick,
            Anchor::TopCenter,
        );
    }
    let lab = TextStyle::new(theme.label_scale, theme.text);
    text::draw_text(
        &mut img,
        px0 + pw / 2.0,
        ybot + 14.0 + text::text_height(theme.tick_scale),
        "Distance along route (km)",
        &lab,
        Anchor::TopCenter,
    );
    text::draw_text(
        &mut img,
        m,
        header + plots_h / 2.0,
        "Altitude MSL (m)",
        &lab.rotated(),
        Anchor::MiddleLeft,
    );
    legend::draw_legend(&mut img, px0 + pw + 24.0, header, &items, None, theme);
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(s: f64, terrain: f64, z: f64) -> RouteSample {
        RouteSample {
            x: s,
            y: 0.0,
            z,
            heading: 0.0,
            pitch: 0.0,
            terrain,
            agl: z - terrain,
            s,
        }
    }

    #[test]
    fn interpolates_between_samples() {
        let v = vec![s(0.0, 100.0, 200.0), s(10.0, 200.0, 300.0)];
        assert_eq!(sample_at(&v, 5.0), (150.0, 250.0));
        assert_eq!(sample_at(&v, -1.0), (100.0, 200.0));
        assert_eq!(sample_at(&v, 99.0), (200.0, 300.0));
    }

    #[test]
    fn empty_inputs_are_errors() {
        let st = ProfileStyle::default();
        assert!(matches!(
            render_profile(&[], &st),
            Err(RenderError::NoRoutes(_))
        ));
        let r = Route {
            planner: "x".into(),
            samples: vec![],
            waypoints: vec![],
            stats: Default::default(),
        };
        assert!(matches!(
            render_profile(&[("x", &r)], &st),
            Err(RenderError::EmptyRoute(_))
        ));
    }
}
