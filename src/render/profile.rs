//! The elevation profile: for each route, the terrain under it, the clearance band (terrain up
//! to terrain + safety margin), the flight altitude and any extra bands (exposure,
//! constraints), against distance along the route.
//!
//! # Method
//! One panel per route, stacked, sharing the distance axis (km) and the altitude axis (m MSL)
//! so routes compare at a glance. Terrain and altitude come from the route's dense samples
//! ([`crate::plan::RouteSample::terrain`], `z`, `s`) as vector polylines; the terrain is filled
//! with the ramp colour of the mean elevation under the routes (stretched over the same range
//! as the map), the clearance band is a translucent polygon bounded by a dashed
//! minimum-safe-altitude line, extra [`super::ProfileBand`]s shade their distance ranges over
//! the panel's height, and the flight altitude is drawn in the planner's colour. Each panel is
//! labelled with the planner, the route length and its minimum and mean height above ground.
//! The title is fitted to the width (wrapped, then shrunk; never clipped).
//!
//! Units: metres; distance axis in kilometres.

use super::colormap::scale;
use super::figure::{Anchor, Color, Figure, Stroke, Text, VAlign};
use super::font::{self, FontWeight};
use super::furniture::{self, LegendItem, format_number, nice_step, nice_ticks};
use super::image::Rgb;
use super::scene::ProfileBand;
use super::style::{RenderError, Theme, check_size};
use crate::plan::Route;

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
    /// Elevation range `(low, high)` in metres the terrain colour is taken from; pass the
    /// workspace's [`crate::terrain::Terrain::elevation_range`] so colours match the map.
    /// `None` uses the range of the terrain under the routes.
    pub elevation_range: Option<(f64, f64)>,
    /// Extra shaded distance ranges (exposure, constraints).
    pub bands: Vec<ProfileBand>,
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
            bands: Vec::new(),
        }
    }
}

impl ProfileStyle {
    /// Checks sizes, the margin, the bands and the theme.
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
        for b in &self.bands {
            if b.spans
                .iter()
                .any(|(a, z)| !(a.is_finite() && z.is_finite()))
            {
                return Err(RenderError::InvalidParameter(format!(
                    "profile band '{}' has non-finite distances",
                    b.label
                )));
            }
        }
        Ok(())
    }
}

const CLEARANCE: Rgb = [255, 120, 40];
const MSA: Rgb = [200, 60, 20];
const GROUND_LINE: Rgb = [92, 70, 50];

/// Most panels one profile stacks (more routes make an unreadable picture).
pub const MAX_PANELS: usize = 16;

/// Draws the elevation profiles of `routes`, one panel each.
pub fn profile_figure(
    routes: &[(&str, &Route)],
    style: &ProfileStyle,
) -> Result<Figure, RenderError> {
    style.validate()?;
    if routes.is_empty() {
        return Err(RenderError::NoRoutes(
            "an elevation profile needs at least one route".into(),
        ));
    }
    if routes.len() > MAX_PANELS {
        return Err(RenderError::InvalidParameter(format!(
            "a profile stacks at most {MAX_PANELS} routes, got {}",
            routes.len()
        )));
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
    let (ls, ts) = (theme.label_size as f32, theme.tick_size as f32);

    // Shared axes.
    let (mut zlo, mut zhi, mut smax) = (f64::MAX, f64::MIN, 0f64);
    for (_, r) in routes {
        for p in &r.samples {
            zlo = zlo.min(p.terrain).min(p.z);
            zhi = zhi.max(p.z).max(p.terrain + margin);
            smax = smax.max(p.s);
        }
    }
    let span = (zhi - zlo).max(10.0);
    let ph = style.panel_height_px as f32;
    let label_px = font::line_height(ls, FontWeight::Bold) + 14.0;
    let ylo = zlo - 0.06 * span;
    let data_top = zhi + 0.04 * span;
    let yhi =
        data_top + (data_top - ylo) * f64::from(label_px) / f64::from((ph - label_px).max(1.0));
    let smax_km = (smax / 1000.0).max(1e-3);
    let ystep = nice_step(yhi - ylo, 5);
    let yticks = nice_ticks(ylo, yhi, 5);
    let xstep = nice_step(smax_km, 10);
    let xticks = nice_ticks(0.0, smax_km, 10);

    // Legend.
    let (tlo, thi) = style.elevation_range.unwrap_or_else(|| {
        let mut lo = f64::MAX;
        let mut hi = f64::MIN;
        for (_, r) in routes {
            for p in &r.samples {
                lo = lo.min(p.terrain);
                hi = hi.max(p.terrain);
            }
        }
        (lo, hi.max(lo + 1e-9))
    });
    let mean_t = {
        let (mut s, mut n) = (0.0, 0.0);
        for (_, r) in routes {
            for p in &r.samples {
                s += p.terrain;
                n += 1.0;
            }
        }
        s / n
    };
    let ground = theme
        .ramp
        .at(((mean_t - tlo) / (thi - tlo)).clamp(0.0, 1.0));
    let mut items = furniture::route_items(routes, theme);
    items.push(LegendItem::patch(
        "Terrain",
        ground.into(),
        Some(GROUND_LINE),
    ));
    items.push(LegendItem::patch(
        format!("Clearance band ({margin:.0} m)"),
        Color::rgba(CLEARANCE, 0.35),
        None,
    ));
    items.push(LegendItem::line(
        "Min. safe altitude",
        MSA,
        1.5,
        Some((6.0, 4.0)),
    ));
    for b in &style.bands {
        items.push(LegendItem::patch(&b.label, Color::rgba(b.color, 0.3), None));
    }
    let (leg_w, leg_h) = furniture::legend_size(&items, None, theme);

    // Layout.
    let m = theme.margin_px as f32;
    let width = style.width_px as f32;
    let title = style
        .title
        .clone()
        .unwrap_or_else(|| "Elevation profile".to_string());
    let subtitle = style.subtitle.clone().unwrap_or_else(|| {
        format!("Terrain under each route, flight altitude and the {margin:.0} m clearance band, against distance")
    });
    let mut fig = Figure::new(style.width_px as u32, 10, theme.background);
    let header = furniture::title_block(&mut fig, &title, Some(&subtitle), width, theme);
    let tick_w = yticks
        .iter()
        .map(|v| font::text_width(&format_number(*v, ystep), ts, FontWeight::Regular))
        .fold(0.0, f32::max);
    let axis_title_h = font::line_height(ls, FontWeight::Regular);
    let px0 = m + axis_title_h + 10.0 + tick_w + 8.0;
    let pw = (width - px0 - 24.0 - leg_w - m).max(100.0);
    let gap = 14.0;
    let n = routes.len() as f32;
    let xaxis_h = font::line_height(ts, FontWeight::Regular) + axis_title_h + 22.0;
    let plots_h = n * ph + (n - 1.0) * gap;
    let height = header + plots_h.max(leg_h) + xaxis_h + m;
    fig.height = (height.ceil() as u32).clamp(1, super::figure::MAX_SIDE);
    let width = (px0 + pw + 24.0 + leg_w + m).max(width);
    fig.width = (width.ceil() as u32).clamp(1, super::figure::MAX_SIDE);

    let to_x = |s_m: f64| px0 + (s_m / 1000.0 / smax_km) as f32 * pw;
    for (ri, (name, route)) in routes.iter().enumerate() {
        let py0 = header + ri as f32 * (ph + gap);
        let to_y = |z: f64| py0 + ((yhi - z) / (yhi - ylo)) as f32 * ph;
        fig.rect(px0, py0, pw, ph, Some([250, 250, 252].into()), None);
        for b in style
            .bands
            .iter()
            .filter(|b| b.route.is_none_or(|k| k == ri))
        {
            for &(a, z) in &b.spans {
                let (xa, xb) = (to_x(a.min(z).max(0.0)), to_x(a.max(z).min(smax)));
                if xb > xa {
                    fig.rect(xa, py0, xb - xa, ph, Some(Color::rgba(b.color, 0.22)), None);
                }
            }
        }
        for &v in &yticks {
            let y = to_y(v);
            fig.line(vec![(px0, y), (px0 + pw, y)], Stroke::new(theme.grid, 1.0));
            fig.line(
                vec![(px0 - 5.0, y), (px0, y)],
                Stroke::new(theme.frame, 1.0),
            );
            fig.text(
                Text::new(format_number(v, ystep), px0 - 8.0, y, ts, theme.muted_text)
                    .anchored(Anchor::End, VAlign::Middle),
            );
        }
        for &v in &xticks {
            let x = to_x(v * 1000.0);
            fig.line(vec![(x, py0), (x, py0 + ph)], Stroke::new(theme.grid, 1.0));
        }
        let samples = &route.samples;
        let bottom = py0 + ph;
        let terrain: Vec<(f32, f32)> = samples
            .iter()
            .map(|p| (to_x(p.s), to_y(p.terrain)))
            .collect();
        let msa: Vec<(f32, f32)> = samples
            .iter()
            .map(|p| (to_x(p.s), to_y(p.terrain + margin)))
            .collect();
        let air: Vec<(f32, f32)> = samples.iter().map(|p| (to_x(p.s), to_y(p.z))).collect();
        let mut band = msa.clone();
        band.extend(terrain.iter().rev().copied());
        fig.polygon(band, Some(Color::rgba(CLEARANCE, 0.35)), None);
        let mut ground_poly = terrain.clone();
        ground_poly.push((terrain[terrain.len() - 1].0, bottom));
        ground_poly.push((terrain[0].0, bottom));
        fig.polygon(ground_poly, Some(ground.into()), None);
        fig.line(terrain, Stroke::new(GROUND_LINE, 1.5));
        fig.line(msa, Stroke::new(MSA, 1.5).dashed(6.0, 4.0));
        let rw = theme.route_width_px as f32;
        fig.line(
            air.clone(),
            Stroke::new(Color::rgba(theme.route_halo, 0.85), rw + 2.0),
        );
        fig.line(air, Stroke::new(theme.route_color(ri), rw));
        fig.rect(px0, py0, pw, ph, None, Some(Stroke::new(theme.frame, 1.0)));

        let agl_min = samples
            .iter()
            .map(|p| p.z - p.terrain)
            .fold(f64::MAX, f64::min);
        let agl_mean = samples.iter().map(|p| p.z - p.terrain).sum::<f64>() / samples.len() as f64;
        let s_end = samples[samples.len() - 1].s;
        let label = format!(
            "{name}: {}, height above ground min {:.0} m, mean {:.0} m",
            furniture::distance_label((s_end / 100.0).round() * 100.0),
            agl_min,
            agl_mean
        );
        let (lsz, lines) = font::fit(&label, ls, FontWeight::Bold, pw - 20.0, 1);
        fig.text(
            Text::new(
                lines.join(" "),
                px0 + 10.0,
                py0 + 7.0,
                lsz,
                scale(theme.route_color(ri), 0.75),
            )
            .bold()
            .halo(theme.background, 2.0),
        );
    }

    // Axes: x ticks under the last panel, titles.
    let ybot = header + plots_h;
    for &v in &xticks {
        let x = to_x(v * 1000.0);
        fig.line(
            vec![(x, ybot), (x, ybot + 5.0)],
            Stroke::new(theme.frame, 1.0),
        );
        fig.text(
            Text::new(format_number(v, xstep), x, ybot + 7.0, ts, theme.muted_text)
                .anchored(Anchor::Middle, VAlign::Top),
        );
    }
    fig.text(
        Text::new(
            "Distance along route (km)",
            px0 + pw / 2.0,
            ybot + 12.0 + font::line_height(ts, FontWeight::Regular),
            ls,
            theme.text,
        )
        .anchored(Anchor::Middle, VAlign::Top),
    );
    fig.text(
        Text::new(
            "Altitude MSL (m)",
            m,
            header + plots_h / 2.0,
            ls,
            theme.text,
        )
        .anchored(Anchor::Middle, VAlign::Top)
        .vertical(),
    );
    furniture::legend(&mut fig, px0 + pw + 24.0, header, &items, None, theme);
    Ok(fig)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::RouteSample;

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
    fn empty_inputs_are_errors() {
        let st = ProfileStyle::default();
        assert!(matches!(
            profile_figure(&[], &st),
            Err(RenderError::NoRoutes(_))
        ));
        let r = Route {
            planner: "x".into(),
            samples: vec![],
            waypoints: vec![],
            stats: Default::default(),
        };
        assert!(matches!(
            profile_figure(&[("x", &r)], &st),
            Err(RenderError::EmptyRoute(_))
        ));
    }

    #[test]
    fn long_titles_fit_and_bands_are_in_the_legend() {
        let r = Route {
            planner: "x".into(),
            samples: vec![s(0.0, 100.0, 200.0), s(5000.0, 300.0, 400.0)],
            waypoints: vec![],
            stats: Default::default(),
        };
        let st = ProfileStyle {
            title: Some("San Gabriel Mountains, Big Tujunga Canyon (SRTM 30 m, UTM 11N) — hybrid-astar — elevation profile".into()),
            width_px: 500,
            bands: vec![ProfileBand {
                label: "Exposed".into(),
                color: [200, 0, 0],
                route: None,
                spans: vec![(1000.0, 2000.0)],
            }],
            ..ProfileStyle::default()
        };
        let f = profile_figure(&[("x", &r)], &st).unwrap();
        for t in f.texts() {
            let (x0, y0, x1, y1) = t.extent();
            assert!(
                x0 >= 0.0 && y0 >= 0.0 && x1 <= f.width as f32 && y1 <= f.height as f32,
                "{}",
                t.text
            );
        }
        assert!(f.texts().iter().any(|t| t.text == "Exposed"));
    }
}
