//! The 2D route map: shaded relief under a hypsometric tint, valley points, each planner's route
//! in its own colour, start and goal, legend, elevation colour bar, scale bar and north arrow.
//!
//! # Method
//! The terrain raster is resampled to fit [`MapStyle::max_map_width_px`] x
//! [`MapStyle::max_map_height_px`] (uniform scale, up or down) by bilinear interpolation of the
//! elevation and of a Horn (1981) hillshade ([`lambert_hillshade`], the same illumination as
//! [`crate::terrain::hillshade()`] written as a normal-vector dot product, without trigonometry
//! per cell, which makes it several times faster on full tiles); cells next to no-fly
//! cells fall back to nearest-neighbour so voids keep crisp edges. Each pixel takes the ramp
//! colour of its elevation, stretched over the workspace's range, modulated by the hillshade
//! relative to level ground ([`super::colormap::shade`]). Geometry is drawn in image space:
//! workspace `(x, y)` maps to cell `(x / cell - 0.5, H - 0.5 - y / cell)` and then to pixels
//! through the [`MapFrame`]. Routes are antialiased polylines over a thin white halo; the first
//! route is drawn last, i.e. on top.
//!
//! Units: workspace metres in, pixels out. North is up.

use rayon::prelude::*;

use super::colormap::shade;
use super::draw::{self, MarkerShape, Stroke};
use super::image::{Image, Rgb};
use super::legend::{self, LegendItem, Symbol};
use super::style::{RenderError, Theme, check_size};
use crate::grid::Grid;
use crate::plan::Route;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Options of the 2D map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapStyle {
    /// The shared look.
    pub theme: Theme,
    /// Title; `None` gives "Routes over `name`" (the terrain's name).
    pub title: Option<String>,
    /// Subtitle; `None` gives the grid size and extent.
    pub subtitle: Option<String>,
    /// Largest width of the map raster in pixels (the legend panel comes on top).
    pub max_map_width_px: usize,
    /// Largest height of the map raster in pixels.
    pub max_map_height_px: usize,
    /// Draw valley points (when a valley map is given).
    pub show_valleys: bool,
}

impl Default for MapStyle {
    fn default() -> Self {
        Self {
            theme: Theme::default(),
            title: None,
            subtitle: None,
            max_map_width_px: 900,
            max_map_height_px: 900,
            show_valleys: true,
        }
    }
}

impl MapStyle {
    /// Checks sizes and the theme.
    pub fn validate(&self) -> Result<(), RenderError> {
        self.theme.validate()?;
        check_size(
            "the map raster",
            self.max_map_width_px,
            self.max_map_height_px,
        )
    }
}

/// Where the terrain raster sits in the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFrame {
    /// Left edge of the map raster (pixels).
    pub x0: f64,
    /// Top edge of the map raster (pixels).
    pub y0: f64,
    /// Pixels per terrain cell.
    pub px_per_cell: f64,
    /// Map raster width (pixels).
    pub width_px: usize,
    /// Map raster height (pixels).
    pub height_px: usize,
    /// Terrain cell size (m).
    pub cell_size_m: f64,
    /// Terrain height in cells.
    pub rows: usize,
}

impl MapFrame {
    /// Pixel coordinates of workspace point `(x, y)` (metres).
    #[inline]
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        let c = x / self.cell_size_m;
        let r = self.rows as f64 - y / self.cell_size_m;
        (
            self.x0 + c * self.px_per_cell,
            self.y0 + r * self.px_per_cell,
        )
    }
}

fn legend_items(
    routes: &[(&str, &Route)],
    valleys: bool,
    no_fly: bool,
    theme: &Theme,
) -> Vec<LegendItem> {
    let mut items = legend::route_items(routes, theme);
    items.extend(legend::endpoint_items(theme));
    if valleys {
        items.push(LegendItem::new("Valley points", Symbol::Dots(theme.valley)));
    }
    if no_fly {
        items.push(LegendItem::new(
            "No data (no-fly)",
            Symbol::Patch {
                color: theme.no_fly,
                alpha: 1.0,
            },
        ));
    }
    items
}

const BAR_W: usize = 18;
const GAP: f64 = 24.0;

/// The layout of the map for `terrain` under `style`: where the raster goes.
pub fn map_frame(terrain: &Terrain, style: &MapStyle) -> MapFrame {
    let theme = &style.theme;
    let (w, h) = (terrain.width() as f64, terrain.height() as f64);
    let s = (style.max_map_width_px as f64 / w).min(style.max_map_height_px as f64 / h);
    let width_px = (w * s).round().max(1.0) as usize;
    let height_px = (h * s).round().max(1.0) as usize;
    let header = legend::title_height(theme, true) as f64;
    MapFrame {
        x0: theme.margin_px as f64,
        y0: header,
        px_per_cell: s,
        width_px,
        height_px,
        cell_size_m: terrain.cell_size(),
        rows: terrain.height(),
    }
}

/// Horn (1981) hillshade in [0, 1] as the Lambert term `max(0, n · sun)` of the surface normal
/// `n ∝ (-dz/dx, -dz/dy, 1)`: mathematically the Burrough & McDonnell formula of
/// [`crate::terrain::hillshade()`] (`cos Z cos S + sin Z sin S cos(A - aspect)`). No-fly cells give
/// `NaN`; no-fly or outside neighbours are replaced by the centre cell.
pub fn lambert_hillshade(terrain: &Terrain, azimuth_deg: f64, altitude_deg: f64) -> Grid<f32> {
    let g = terrain.elevation();
    let (w, h) = (g.width(), g.height());
    let d = g.data();
    let inv8 = 1.0 / (8.0 * terrain.cell_size());
    let (az, alt) = (azimuth_deg.to_radians(), altitude_deg.to_radians());
    let sun = [alt.cos() * az.sin(), alt.cos() * az.cos(), alt.sin()];
    let mut out = vec![f32::NAN; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        let rn = r.saturating_sub(1);
        let rs = (r + 1).min(h - 1);
        for (c, px) in row.iter_mut().enumerate() {
            let z0 = d[r * w + c];
            if z0.is_nan() {
                continue;
            }
            let cw = c.saturating_sub(1);
            let ce = (c + 1).min(w - 1);
            let z = |rr: usize, cc: usize| -> f64 {
                let v = d[rr * w + cc];
                f64::from(if v.is_nan() { z0 } else { v })
            };
            let dzdx = ((z(rn, ce) + 2.0 * z(r, ce) + z(rs, ce))
                - (z(rn, cw) + 2.0 * z(r, cw) + z(rs, cw)))
                * inv8;
            let dzdy = ((z(rn, cw) + 2.0 * z(rn, c) + z(rn, ce))
                - (z(rs, cw) + 2.0 * z(rs, c) + z(rs, ce)))
                * inv8;
            let dot = -dzdx * sun[0] - dzdy * sun[1] + sun[2];
            let v = dot / (dzdx * dzdx + dzdy * dzdy + 1.0).sqrt();
            *px = v.clamp(0.0, 1.0) as f32;
        }
    });
    Grid::from_vec(w, h, out).expect("size")
}

/// Shaded, tinted terrain pixels for a `frame.width_px` x `frame.height_px` raster.
pub(crate) fn relief_raster(
    terrain: &Terrain,
    theme: &Theme,
    out_w: usize,
    out_h: usize,
    px_per_cell: f64,
) -> Vec<Rgb> {
    let shadeg = lambert_hillshade(terrain, theme.sun_azimuth_deg, theme.sun_altitude_deg);
    let flat = (90.0 - theme.sun_altitude_deg).to_radians().cos();
    let (lo, hi) = terrain.elevation_range();
    let span = (hi - lo).max(1e-9);
    let lut = theme.ramp.table(1024);
    let elev = terrain.elevation();
    let (gw, gh) = (elev.width(), elev.height());
    let (ed, sd) = (elev.data(), shadeg.data());
    let mut out = vec![theme.no_fly; out_w * out_h];
    out.par_chunks_mut(out_w).enumerate().for_each(|(py, row)| {
        let fr = ((py as f64 + 0.5) / px_per_cell - 0.5).clamp(0.0, (gh - 1) as f64);
        let r0 = (fr as usize).min(gh.saturating_sub(2));
        let ty = fr - r0 as f64;
        let r1 = (r0 + 1).min(gh - 1);
        for (px, pix) in row.iter_mut().enumerate() {
            let fc = ((px as f64 + 0.5) / px_per_cell - 0.5).clamp(0.0, (gw - 1) as f64);
            let c0 = (fc as usize).min(gw.saturating_sub(2));
            let tx = fc - c0 as f64;
            let c1 = (c0 + 1).min(gw - 1);
            let idx = [r0 * gw + c0, r0 * gw + c1, r1 * gw + c0, r1 * gw + c1];
            let wts = [
                (1.0 - tx) * (1.0 - ty),
                tx * (1.0 - ty),
                (1.0 - tx) * ty,
                tx * ty,
            ];
            let (z, h) = if idx.iter().all(|&i| ed[i].is_finite()) {
                let mut z = 0.0;
                let mut h = 0.0;
                for k in 0..4 {
                    z += wts[k] * f64::from(ed[idx[k]]);
                    h += wts[k] * f64::from(sd[idx[k]]);
                }
                (z, h)
            } else {
                let k = (0..4)
                    .max_by(|&a, &b| wts[a].total_cmp(&wts[b]))
                    .unwrap_or(0);
                (f64::from(ed[idx[k]]), f64::from(sd[idx[k]]))
            };
            if z.is_finite() {
                let t = ((z - lo) / span).clamp(0.0, 1.0);
                let c = lut[(t * 1023.0).round() as usize];
                *pix = shade(c, h, flat, theme.relief_strength);
            }
        }
    });
    out
}

/// Draws the 2D map of `routes` (label, route) over `terrain`, with `valleys` points when
/// given, and `start` / `goal` (workspace metres) marked.
pub fn render_map(
    terrain: &Terrain,
    valleys: Option<&ValleyMap>,
    routes: &[(&str, &Route)],
    start: (f64, f64),
    goal: (f64, f64),
    style: &MapStyle,
) -> Result<Image, RenderError> {
    style.validate()?;
    super::style::check_scene(terrain, valleys, start, goal)?;
    let theme = &style.theme;
    let frame = map_frame(terrain, style);
    let show_valleys = style.show_valleys && valleys.is_some();
    let items = legend_items(routes, show_valleys, terrain.nodata.no_fly_cells > 0, theme);
    let (lo, hi) = terrain.elevation_range();
    let (leg_w, leg_h) = legend::legend_size(&items, None, theme);
    let cb_w = legend::colorbar_width(lo, hi, BAR_W, "Elevation", theme);
    let panel_w = leg_w.max(cb_w) as f64;
    let bar_h = (frame.height_px as f64 * 0.45).clamp(120.0, 320.0);
    let cb_h = bar_h + crate::render::text::text_height(theme.label_scale) + 16.0;
    let panel_h = cb_h + GAP + leg_h as f64;
    let m = theme.margin_px as f64;
    let width = (frame.x0 + frame.width_px as f64 + GAP + panel_w + m).ceil() as usize;
    let height = (frame.y0 + (frame.height_px as f64).max(panel_h) + m).ceil() as usize;
    let mut img = Image::new(width, height, theme.background);

    // Title.
    let title = style
        .title
        .clone()
        .unwrap_or_else(|| format!("Routes over {}", terrain.name));
    let (ew, eh) = terrain.extent();
    let subtitle = style.subtitle.clone().unwrap_or_else(|| {
        format!(
            "{} x {} cells at {:.0} m, {:.1} x {:.1} km, elevation {:.0}-{:.0} m",
            terrain.width(),
            terrain.height(),
            terrain.cell_size(),
            ew / 1000.0,
            eh / 1000.0,
            lo,
            hi
        )
    });
    legend::draw_title(&mut img, &title, Some(&subtitle), theme);

    // Relief raster.
    let raster = relief_raster(
        terrain,
        theme,
        frame.width_px,
        frame.height_px,
        frame.px_per_cell,
    );
    let (x0, y0) = (frame.x0.round() as i64, frame.y0.round() as i64);
    for (i, c) in raster.iter().enumerate() {
        let (px, py) = (i % frame.width_px, i / frame.width_px);
        img.put(x0 + px as i64, y0 + py as i64, *c);
    }

    // Valley points.
    if let (true, Some(v)) = (show_valleys, valleys) {
        let s = frame.px_per_cell;
        let mask = v.mask();
        let mw = mask.width();
        for (i, _) in mask.data().iter().enumerate().filter(|(_, b)| **b) {
            let (c, r) = (i % mw, i / mw);
            let cx = frame.x0 + (c as f64 + 0.5) * s;
            let cy = frame.y0 + (r as f64 + 0.5) * s;
            if s >= 2.0 {
                draw::fill_circle(&mut img, cx, cy, (0.32 * s).min(3.0), theme.valley, 0.95);
            } else {
                img.blend(cx.floor() as i64, cy.floor() as i64, theme.valley, 0.9);
            }
        }
    }

    // Routes: the first one on top.
    for (i, (_, route)) in routes.iter().enumerate().rev() {
        let pts: Vec<(f64, f64)> = route
            .samples
            .iter()
            .map(|p| frame.to_px(p.x, p.y))
            .collect();
        draw::polyline(
            &mut img,
            &pts,
            &Stroke::solid(theme.route_halo, theme.route_width_px + 2.5).with_alpha(0.85),
        );
        draw::polyline(
            &mut img,
            &pts,
            &Stroke::solid(theme.route_color(i), theme.route_width_px),
        );
    }

    // Start and goal.
    let (sx, sy) = frame.to_px(start.0, start.1);
    draw::marker(
        &mut img,
        MarkerShape::Circle,
        sx,
        sy,
        7.0,
        theme.start,
        theme.text,
    );
    let (gx, gy) = frame.to_px(goal.0, goal.1);
    draw::marker(
        &mut img,
        MarkerShape::Star,
        gx,
        gy,
        9.0,
        theme.goal,
        theme.text,
    );

    // Map furniture.
    let (fw, fh) = (frame.width_px as f64, frame.height_px as f64);
    legend::draw_scale_bar(
        &mut img,
        frame.x0 + 10.0,
        frame.y0 + fh - 10.0,
        frame.px_per_cell / terrain.cell_size(),
        (fw * 0.3).max(40.0),
        theme,
    );
    if fw >= 120.0 && fh >= 120.0 {
        legend::draw_north_arrow(&mut img, frame.x0 + fw - 30.0, frame.y0 + 40.0, 36.0, theme);
    }
    draw::rect_outline(
        &mut img,
        x0 - 1,
        y0 - 1,
        frame.width_px as i64 + 2,
        frame.height_px as i64 + 2,
        theme.frame,
    );

    // Side panel: colour bar then legend.
    let px = frame.x0 + fw + GAP;
    legend::draw_colorbar(
        &mut img,
        px,
        frame.y0,
        BAR_W,
        bar_h.round() as usize,
        lo,
        hi,
        "Elevation",
        theme,
    );
    legend::draw_legend(&mut img, px, frame.y0 + cb_h + GAP, &items, None, theme);
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambert_hillshade_matches_the_terrain_hillshade() {
        let t = Terrain::from_fn(30, 20, 25.0, "bumps", |x, y| {
            300.0 * (x / 200.0).sin() * (y / 150.0).cos() + 0.2 * x
        })
        .unwrap();
        let a = crate::terrain::hillshade(&t, 315.0, 45.0, 1.0);
        let b = lambert_hillshade(&t, 315.0, 45.0);
        for (p, q) in a.data().iter().zip(b.data()) {
            assert!((p - q).abs() < 1e-4, "{p} vs {q}");
        }
    }
}
