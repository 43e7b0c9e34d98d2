//! The 2D route map (cf. the paper's Figures 9–15 (a)): shaded relief under a hypsometric tint,
//! a labelled lat/lon graticule, valley lines (thin, translucent), mission overlays (no-fly
//! zones, threats, via-points), each planner's route in its own colour over a white halo, start
//! and goal, scale bar, north arrow (pointing to true north), colour bar and legend.
//!
//! # Method
//! The map shows [`Scene::window`]: by default the routes with context, or the whole
//! workspace. The window is scaled uniformly to fit [`MapStyle::max_map_width_px`] x
//! [`MapStyle::max_map_height_px`]; each raster pixel samples the elevation and a Horn (1981)
//! hillshade ([`lambert_hillshade`]) bilinearly (nearest next to no-data cells, which keep crisp
//! edges), takes the ramp colour of its elevation stretched over the workspace's range and is
//! modulated by the relief ([`super::colormap::shade`]). Everything else is vector: valley
//! lines are the valley mask's 8-connected cells chained into polylines
//! ([`valley_polylines`]), the graticule's meridians and parallels are traced through the
//! workspace's projection ([`crate::terrain::Terrain::from_latlon`]) so they stay correct on
//! UTM grids, and routes are anti-aliased polylines.
//!
//! Units: workspace metres in, pixels out. Grid north is up.

use std::sync::Arc;

use rayon::prelude::*;

use super::colormap::shade;
use super::figure::{Anchor, Color, Element, Figure, Raster, Stroke, Text, VAlign};
use super::font::{self, FontWeight};
use super::furniture::{self, LegendItem, MarkerShape, Symbol};
use super::image::Rgb;
use super::scene::Scene;
use super::style::{RenderError, Theme, check_size};
use crate::grid::Grid;
use crate::terrain::Terrain;

/// Options of the 2D map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapStyle {
    /// The shared look.
    pub theme: Theme,
    /// Title; `None` gives "Routes over `name`" (the terrain's name).
    pub title: Option<String>,
    /// Subtitle; `None` gives the window's size and the workspace grid.
    pub subtitle: Option<String>,
    /// Largest width of the map raster in pixels.
    pub max_map_width_px: usize,
    /// Largest height of the map raster in pixels.
    pub max_map_height_px: usize,
    /// Draw valley lines (when a valley map is given).
    pub show_valleys: bool,
    /// Draw the lat/lon graticule (when the workspace is georeferenced).
    pub graticule: bool,
    /// Draw start and goal (and list them in the legend).
    pub endpoints: bool,
    /// Draw every valley cell as an opaque pixel mark instead of thin valley lines (the valley
    /// detector's own picture).
    pub valley_cells: bool,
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
            graticule: true,
            endpoints: true,
            valley_cells: false,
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

/// Where the map window sits in the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFrame {
    /// Left edge of the map (pixels).
    pub x0: f64,
    /// Top edge of the map (pixels).
    pub y0: f64,
    /// Pixels per metre.
    pub px_per_m: f64,
    /// Map width (pixels).
    pub width_px: usize,
    /// Map height (pixels).
    pub height_px: usize,
    /// The workspace window `(x0, y0, x1, y1)` in metres.
    pub window: (f64, f64, f64, f64),
}

impl MapFrame {
    /// Pixel coordinates of workspace point `(x, y)` (metres).
    #[inline]
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.x0 + (x - self.window.0) * self.px_per_m,
            self.y0 + (self.window.3 - y) * self.px_per_m,
        )
    }

    #[inline]
    fn px32(&self, x: f64, y: f64) -> (f32, f32) {
        let (a, b) = self.to_px(x, y);
        (a as f32, b as f32)
    }
}

/// Horn (1981) hillshade in [0, 1] as the Lambert term `max(0, n · sun)` of the surface normal
/// `n ∝ (-dz/dx, -dz/dy, 1)`: mathematically the Burrough & McDonnell formula of
/// [`crate::terrain::hillshade()`]. No-fly cells give `NaN`; no-fly or outside neighbours are
/// replaced by the centre cell. Only cells in columns `c0..c1` and rows `r0..r1` are computed
/// (the others are `NaN`).
pub fn lambert_hillshade_window(
    terrain: &Terrain,
    azimuth_deg: f64,
    altitude_deg: f64,
    (c0, r0, c1, r1): (usize, usize, usize, usize),
) -> Grid<f32> {
    let g = terrain.elevation();
    let (w, h) = (g.width(), g.height());
    let (c1, r1) = (c1.min(w), r1.min(h));
    let d = g.data();
    let inv8 = 1.0 / (8.0 * terrain.cell_size());
    let (az, alt) = (azimuth_deg.to_radians(), altitude_deg.to_radians());
    let sun = [alt.cos() * az.sin(), alt.cos() * az.cos(), alt.sin()];
    let mut out = vec![f32::NAN; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        if r < r0 || r >= r1 {
            return;
        }
        let rn = r.saturating_sub(1);
        let rs = (r + 1).min(h - 1);
        for (c, px) in row.iter_mut().enumerate().take(c1).skip(c0) {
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

/// [`lambert_hillshade_window`] over the whole grid.
pub fn lambert_hillshade(terrain: &Terrain, azimuth_deg: f64, altitude_deg: f64) -> Grid<f32> {
    lambert_hillshade_window(
        terrain,
        azimuth_deg,
        altitude_deg,
        (0, 0, terrain.width(), terrain.height()),
    )
}

/// The cell range `(c0, r0, c1, r1)` (end exclusive) covering a workspace window, plus one cell.
pub(crate) fn window_cells(
    terrain: &Terrain,
    win: (f64, f64, f64, f64),
) -> (usize, usize, usize, usize) {
    let cs = terrain.cell_size();
    let (w, h) = (terrain.width(), terrain.height());
    let hf = h as f64;
    let c0 = ((win.0 / cs).floor() as i64 - 1).clamp(0, w as i64) as usize;
    let c1 = ((win.2 / cs).ceil() as i64 + 1).clamp(0, w as i64) as usize;
    let r0 = ((hf - win.3 / cs).floor() as i64 - 1).clamp(0, h as i64) as usize;
    let r1 = ((hf - win.1 / cs).ceil() as i64 + 1).clamp(0, h as i64) as usize;
    (c0, r0, c1.max(c0 + 1).min(w), r1.max(r0 + 1).min(h))
}

/// Shaded, tinted terrain pixels of the map window.
pub(crate) fn relief_raster(terrain: &Terrain, theme: &Theme, frame: &MapFrame) -> Vec<Rgb> {
    let cells = window_cells(terrain, frame.window);
    let shadeg = lambert_hillshade_window(
        terrain,
        theme.sun_azimuth_deg,
        theme.sun_altitude_deg,
        cells,
    );
    let flat = (90.0 - theme.sun_altitude_deg).to_radians().cos();
    let (lo, hi) = terrain.elevation_range();
    let span = (hi - lo).max(1e-9);
    let lut = theme.ramp.table(1024);
    let elev = terrain.elevation();
    let (gw, gh) = (elev.width(), elev.height());
    let (ed, sd) = (elev.data(), shadeg.data());
    let (out_w, out_h) = (frame.width_px, frame.height_px);
    let cs = terrain.cell_size();
    let mut out = vec![theme.no_fly; out_w * out_h];
    out.par_chunks_mut(out_w).enumerate().for_each(|(py, row)| {
        let y = frame.window.3 - (py as f64 + 0.5) / frame.px_per_m;
        let fr = (gh as f64 - y / cs - 0.5).clamp(0.0, (gh - 1) as f64);
        let r0 = (fr as usize).min(gh.saturating_sub(2));
        let ty = fr - r0 as f64;
        let r1 = (r0 + 1).min(gh - 1);
        for (px, pix) in row.iter_mut().enumerate() {
            let x = frame.window.0 + (px as f64 + 0.5) / frame.px_per_m;
            let fc = (x / cs - 0.5).clamp(0.0, (gw - 1) as f64);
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
            let (z, h) = if idx.iter().all(|&i| ed[i].is_finite() && sd[i].is_finite()) {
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
                let c = lut[(t * 1023.0 + 0.5) as usize];
                *pix = shade(
                    c,
                    if h.is_finite() { h } else { flat },
                    flat,
                    theme.relief_strength,
                );
            }
        }
    });
    out
}

/// The valley mask's cells inside `cells` chained into polylines of `(col, row)`: 8-connected
/// neighbours are joined, a diagonal only where no orthogonal path joins the two cells; walks
/// start at ends and junctions, then close the remaining loops.
pub fn valley_polylines(
    mask: &Grid<bool>,
    cells: (usize, usize, usize, usize),
) -> Vec<Vec<(usize, usize)>> {
    let (c0, r0, c1, r1) = cells;
    let on = |c: i64, r: i64| -> bool {
        c >= c0 as i64
            && r >= r0 as i64
            && c < c1 as i64
            && r < r1 as i64
            && *mask.at(c as usize, r as usize)
    };
    let nbrs = |c: usize, r: usize| -> Vec<(usize, usize)> {
        let (ci, ri) = (c as i64, r as i64);
        let mut v = Vec::with_capacity(8);
        for (dc, dr) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            if on(ci + dc, ri + dr) {
                v.push(((ci + dc) as usize, (ri + dr) as usize));
            }
        }
        for (dc, dr) in [(1i64, 1i64), (1, -1), (-1, 1), (-1, -1)] {
            if on(ci + dc, ri + dr) && !on(ci + dc, ri) && !on(ci, ri + dr) {
                v.push(((ci + dc) as usize, (ri + dr) as usize));
            }
        }
        v
    };
    let w = c1 - c0;
    let key = |c: usize, r: usize| (r - r0) * w + (c - c0);
    let mut used: std::collections::HashSet<(usize, usize)> = std::collections::HashSet::new();
    let edge = |a: usize, b: usize| (a.min(b), a.max(b));
    let mut lines = Vec::new();
    let mut walk_from =
        |c: usize, r: usize, used: &mut std::collections::HashSet<(usize, usize)>| {
            for first in nbrs(c, r) {
                if used.contains(&edge(key(c, r), key(first.0, first.1))) {
                    continue;
                }
                let mut line = vec![(c, r)];
                let mut cur = (c, r);
                let mut next = Some(first);
                while let Some(n) = next {
                    used.insert(edge(key(cur.0, cur.1), key(n.0, n.1)));
                    line.push(n);
                    let ns = nbrs(n.0, n.1);
                    if ns.len() != 2 {
                        break;
                    }
                    cur = n;
                    next = ns
                        .into_iter()
                        .find(|m| !used.contains(&edge(key(cur.0, cur.1), key(m.0, m.1))));
                }
                lines.push(line);
            }
        };
    for pass in 0..2 {
        for r in r0..r1 {
            for c in c0..c1 {
                if !*mask.at(c, r) {
                    continue;
                }
                let deg = nbrs(c, r).len();
                if (pass == 0 && deg != 2) || pass == 1 {
                    walk_from(c, r, &mut used);
                }
            }
        }
    }
    lines
}

/// Chaikin corner cutting, `iterations` times, keeping both ends: the 8-connected chains of
/// cell centres become smooth lines instead of stair steps (each pass moves a corner by at
/// most a quarter of its shorter segment, so the line stays within half a cell of the cells).
pub fn chaikin(pts: &[(f32, f32)], iterations: usize) -> Vec<(f32, f32)> {
    let mut cur = pts.to_vec();
    for _ in 0..iterations {
        if cur.len() < 3 {
            break;
        }
        let closed = cur.len() > 3 && cur.first() == cur.last();
        let mut next = Vec::with_capacity(2 * cur.len());
        if !closed {
            next.push(cur[0]);
        }
        for w in cur.windows(2) {
            let (a, b) = (w[0], w[1]);
            next.push((0.75 * a.0 + 0.25 * b.0, 0.75 * a.1 + 0.25 * b.1));
            next.push((0.25 * a.0 + 0.75 * b.0, 0.25 * a.1 + 0.75 * b.1));
        }
        if closed {
            let first = next[0];
            next.push(first);
        } else {
            next.push(*cur.last().expect("at least three points"));
        }
        cur = next;
    }
    cur
}

/// Picture layout of the map for `scene` under `style`.
pub fn map_frame(scene: &Scene<'_>, style: &MapStyle, left: f64, top: f64) -> MapFrame {
    let win = scene.window();
    let (ww, wh) = ((win.2 - win.0).max(1e-6), (win.3 - win.1).max(1e-6));
    let s = (style.max_map_width_px as f64 / ww).min(style.max_map_height_px as f64 / wh);
    MapFrame {
        x0: left,
        y0: top,
        px_per_m: s,
        width_px: (ww * s).round().max(1.0) as usize,
        height_px: (wh * s).round().max(1.0) as usize,
        window: win,
    }
}

/// A graticule step (degrees) giving about 3–6 lines over `span` degrees.
pub fn graticule_step(span: f64) -> f64 {
    const STEPS: [f64; 14] = [
        1.0 / 60.0,
        2.0 / 60.0,
        5.0 / 60.0,
        10.0 / 60.0,
        15.0 / 60.0,
        20.0 / 60.0,
        0.5,
        1.0,
        2.0,
        5.0,
        10.0,
        15.0,
        30.0,
        45.0,
    ];
    STEPS.into_iter().find(|s| span / s <= 6.0).unwrap_or(90.0)
}

/// "34°20′N", "118°5′W", "12°E".
pub fn format_angle(v: f64, pos: char, neg: char) -> String {
    let h = if v < 0.0 { neg } else { pos };
    let total = (v.abs() * 60.0).round() as i64;
    let (d, m) = (total / 60, total % 60);
    if m == 0 {
        format!("{d}°{h}")
    } else {
        format!("{d}°{m:02}′{h}")
    }
}

struct Graticule {
    lines: Vec<Vec<(f32, f32)>>,
    /// Labels along the bottom edge (x, text) and the left edge (y, text).
    bottom: Vec<(f32, String)>,
    left: Vec<(f32, String)>,
}

fn graticule(terrain: &Terrain, f: &MapFrame) -> Option<Graticule> {
    let (x0, y0, x1, y1) = f.window;
    let mut lats = Vec::new();
    let mut lons = Vec::new();
    for i in 0..=16 {
        let t = f64::from(i) / 16.0;
        for (x, y) in [
            (x0 + t * (x1 - x0), y0),
            (x0 + t * (x1 - x0), y1),
            (x0, y0 + t * (y1 - y0)),
            (x1, y0 + t * (y1 - y0)),
        ] {
            let (la, lo) = terrain.to_latlon(x, y).ok()?;
            if !(la.is_finite() && lo.is_finite()) {
                return None;
            }
            lats.push(la);
            lons.push(lo);
        }
    }
    let mm = |v: &[f64]| {
        v.iter()
            .fold((f64::MAX, f64::MIN), |a, &b| (a.0.min(b), a.1.max(b)))
    };
    let (la0, la1) = mm(&lats);
    let (lo0, lo1) = mm(&lons);
    let step = graticule_step((la1 - la0).max(lo1 - lo0));
    let (bx, by) = (
        f.x0 as f32 + f.width_px as f32,
        f.y0 as f32 + f.height_px as f32,
    );
    let mut g = Graticule {
        lines: Vec::new(),
        bottom: Vec::new(),
        left: Vec::new(),
    };
    let trace = |pts: Vec<(f64, f64)>| -> Vec<(f32, f32)> {
        pts.into_iter()
            .filter_map(|(la, lo)| terrain.from_latlon(la, lo).ok())
            .map(|(x, y)| f.px32(x, y))
            .collect()
    };
    let n = 48;
    let mut k = (lo0 / step).ceil() as i64;
    while (k as f64) * step <= lo1 && g.lines.len() < 64 {
        let lon = k as f64 * step;
        let line = trace(
            (0..=n)
                .map(|i| (la0 + (la1 - la0) * f64::from(i) / f64::from(n), lon))
                .collect(),
        );
        if let Some(x) = crossing(&line, |p| p.1 - by).map(|p| p.0)
            && x >= f.x0 as f32 + 10.0
            && x <= bx - 10.0
        {
            g.bottom.push((x, format_angle(lon, 'E', 'W')));
        }
        g.lines.push(line);
        k += 1;
    }
    let mut k = (la0 / step).ceil() as i64;
    while (k as f64) * step <= la1 && g.lines.len() < 128 {
        let lat = k as f64 * step;
        let line = trace(
            (0..=n)
                .map(|i| (lat, lo0 + (lo1 - lo0) * f64::from(i) / f64::from(n)))
                .collect(),
        );
        if let Some(y) = crossing(&line, |p| p.0 - f.x0 as f32).map(|p| p.1)
            && y >= f.y0 as f32 + 10.0
            && y <= by - 10.0
        {
            g.left.push((y, format_angle(lat, 'N', 'S')));
        }
        g.lines.push(line);
        k += 1;
    }
    Some(g)
}

/// The first point where `f` changes sign along the polyline.
fn crossing(line: &[(f32, f32)], f: impl Fn((f32, f32)) -> f32) -> Option<(f32, f32)> {
    for w in line.windows(2) {
        let (a, b) = (f(w[0]), f(w[1]));
        if a == 0.0 {
            return Some(w[0]);
        }
        if (a < 0.0) != (b < 0.0) {
            let t = a / (a - b);
            return Some((
                w[0].0 + t * (w[1].0 - w[0].0),
                w[0].1 + t * (w[1].1 - w[0].1),
            ));
        }
    }
    None
}

/// Clockwise angle (radians) from the picture's up to true north at workspace `(x, y)`.
pub(crate) fn north_angle(terrain: &Terrain, x: f64, y: f64) -> f32 {
    let Ok((la, lo)) = terrain.to_latlon(x, y) else {
        return 0.0;
    };
    let Ok((nx, ny)) = terrain.from_latlon(la + 0.01, lo) else {
        return 0.0;
    };
    let a = (nx - x).atan2(ny - y);
    if a.is_finite() { a as f32 } else { 0.0 }
}

const BAR_W: f32 = 16.0;
const GAP: f32 = 24.0;

/// Legend rows of the map.
fn legend_items(scene: &Scene<'_>, style: &MapStyle, show_valleys: bool) -> Vec<LegendItem> {
    let theme = &style.theme;
    let mut items = furniture::route_items(scene.routes, theme);
    if style.endpoints {
        items.extend(furniture::endpoint_items(theme));
    }
    let o = &scene.overlays;
    if !o.via_points.is_empty() {
        items.push(LegendItem::new(
            "Via-point",
            Symbol::Marker {
                shape: MarkerShape::Diamond,
                fill: theme.via,
                outline: theme.text,
            },
        ));
    }
    if !o.no_fly_zones.is_empty() {
        items.push(LegendItem::patch(
            "No-fly zone",
            Color::rgba(theme.no_fly_zone, 0.3),
            Some(theme.no_fly_zone),
        ));
    }
    if !o.threats.is_empty() {
        items.push(LegendItem::new(
            "Threat",
            Symbol::Marker {
                shape: MarkerShape::Triangle,
                fill: theme.threat,
                outline: theme.text,
            },
        ));
    }
    if show_valleys && style.valley_cells {
        let n = scene.valleys.map_or(0, |v| v.len());
        items.push(LegendItem::patch(
            format!("Valley cells ({n})"),
            theme.valley.into(),
            None,
        ));
    } else if show_valleys {
        items.push(LegendItem::line(
            "Valley lines",
            Color::rgba(theme.valley, (theme.valley_alpha as f32 * 1.6).min(1.0)),
            1.6,
            None,
        ));
    }
    if scene.terrain.nodata.no_fly_cells > 0 {
        items.push(LegendItem::patch(
            "No data",
            theme.no_fly.into(),
            Some(theme.grid),
        ));
    }
    items
}

/// Appends the route, endpoint and overlay vector layers of the map (clipped by the caller).
fn map_layers(
    fig: &mut Vec<Element>,
    scene: &Scene<'_>,
    frame: &MapFrame,
    show_valleys: bool,
    theme: &Theme,
) {
    let mut sub = Figure::new(1, 1, theme.background);
    let terrain = scene.terrain;
    // Valley lines: thin, translucent.
    if let (true, Some(v)) = (show_valleys, scene.valleys) {
        let cells = window_cells(terrain, frame.window);
        let width = (frame.px_per_m * terrain.cell_size() * 0.6).clamp(0.8, 1.6) as f32;
        let stroke = Stroke::new(Color::rgba(theme.valley, theme.valley_alpha as f32), width);
        for line in valley_polylines(v.mask(), cells) {
            let pts: Vec<(f32, f32)> = line
                .into_iter()
                .map(|(c, r)| {
                    let (x, y) = terrain.cell_center(c, r);
                    frame.px32(x, y)
                })
                .collect();
            if pts.len() == 1 {
                sub.circle(pts[0].0, pts[0].1, width / 2.0, Some(stroke.color), None);
            } else {
                sub.line(chaikin(&pts, 2), stroke);
            }
        }
    }
    let o = &scene.overlays;
    for zone in &o.no_fly_zones {
        let pts: Vec<(f32, f32)> = zone.iter().map(|p| frame.px32(p.0, p.1)).collect();
        sub.polygon(
            pts,
            Some(Color::rgba(theme.no_fly_zone, 0.22)),
            Some(Stroke::new(Color::rgba(theme.no_fly_zone, 0.9), 1.8).dashed(7.0, 4.0)),
        );
    }
    for t in &o.threats {
        let (cx, cy) = frame.px32(t.x, t.y);
        if let Some(r) = t.radius_m.filter(|r| r.is_finite() && *r > 0.0) {
            sub.circle(
                cx,
                cy,
                (r * frame.px_per_m) as f32,
                Some(Color::rgba(theme.threat, 0.12)),
                Some(Stroke::new(Color::rgba(theme.threat, 0.85), 1.5).dashed(5.0, 4.0)),
            );
        }
    }
    // Routes, the first on top.
    let rw = theme.route_width_px as f32;
    for (i, (_, route)) in scene.routes.iter().enumerate().rev() {
        let pts: Vec<(f32, f32)> = route.samples.iter().map(|p| frame.px32(p.x, p.y)).collect();
        sub.line(
            pts.clone(),
            Stroke::new(Color::rgba(theme.route_halo, 0.9), rw + 3.0),
        );
        sub.line(pts, Stroke::new(theme.route_color(i), rw));
    }
    fig.append(&mut sub.elements);
}

/// Draws the 2D map of `scene`.
pub fn map_figure(scene: &Scene<'_>, style: &MapStyle) -> Result<Figure, RenderError> {
    style.validate()?;
    super::style::check_scene(scene)?;
    let theme = &style.theme;
    let terrain = scene.terrain;
    let show_valleys = style.show_valleys && scene.valleys.is_some();
    let items = legend_items(scene, style, show_valleys);
    let (lo, hi) = terrain.elevation_range();
    let (leg_w, leg_h) = furniture::legend_size(&items, None, theme);
    let cb_w = furniture::colorbar_width(lo, hi, BAR_W, "Elevation (m)", theme);
    let panel_w = leg_w.max(cb_w);
    let m = theme.margin_px as f32;
    let ts = theme.tick_size as f32;
    let lat_label_w = font::text_width("88°88′N", ts, FontWeight::Regular) + 8.0;
    let left = m + if style.graticule { lat_label_w } else { 0.0 };

    // Width first (the title fits it), then the header height.
    let probe = map_frame(scene, style, f64::from(left), 0.0);
    let width = left + probe.width_px as f32 + GAP + panel_w + m;
    let title = style
        .title
        .clone()
        .unwrap_or_else(|| format!("Routes over {}", terrain.name));
    let (x0, y0, x1, y1) = probe.window;
    let subtitle = style.subtitle.clone().unwrap_or_else(|| {
        format!(
            "{:.1} × {:.1} km shown of a {} × {} grid at {:.0} m; elevation {:.0}–{:.0} m",
            (x1 - x0) / 1000.0,
            (y1 - y0) / 1000.0,
            terrain.width(),
            terrain.height(),
            terrain.cell_size(),
            lo,
            hi
        )
    });
    let mut header_fig = Figure::new(width.ceil() as u32, 10, theme.background);
    let header = furniture::title_block(&mut header_fig, &title, Some(&subtitle), width, theme);
    let frame = map_frame(scene, style, f64::from(left), f64::from(header));
    let (fx, fy) = (frame.x0 as f32, frame.y0 as f32);
    let (fw, fh) = (frame.width_px as f32, frame.height_px as f32);
    let bar_h = (fh * 0.4).clamp(100.0, 300.0);
    let cb_h = furniture::colorbar_heading_height(theme) + bar_h;
    let label_h = font::line_height(ts, FontWeight::Regular) + 8.0;
    let height = (fy + fh.max(cb_h + GAP + leg_h) + label_h + m).ceil();
    let mut fig = Figure::new(width.ceil() as u32, height as u32, theme.background);
    fig.elements.append(&mut header_fig.elements);

    // Relief.
    let mut raster = relief_raster(terrain, theme, &frame);
    if let (true, true, Some(v)) = (show_valleys, style.valley_cells, scene.valleys) {
        let (c0, r0, c1, r1) = window_cells(terrain, frame.window);
        let mask = v.mask();
        let half = (frame.px_per_m * terrain.cell_size() / 2.0).max(0.5);
        for r in r0..r1 {
            for c in c0..c1 {
                if !*mask.at(c, r) {
                    continue;
                }
                let (x, y) = terrain.cell_center(c, r);
                let (px, py) = frame.to_px(x, y);
                let (px, py) = (px - frame.x0, py - frame.y0);
                let (xa, xb) = (
                    (px - half).round().max(0.0) as usize,
                    ((px + half).round() as usize).max((px - half).round().max(0.0) as usize + 1),
                );
                let (ya, yb) = (
                    (py - half).round().max(0.0) as usize,
                    ((py + half).round() as usize).max((py - half).round().max(0.0) as usize + 1),
                );
                for yy in ya..yb.min(frame.height_px) {
                    for xx in xa..xb.min(frame.width_px) {
                        raster[yy * frame.width_px + xx] = theme.valley;
                    }
                }
            }
        }
    }
    fig.push(Element::Raster {
        x: fx,
        y: fy,
        scale: 1.0,
        image: Arc::new(Raster {
            width: frame.width_px,
            height: frame.height_px,
            pixels: raster,
        }),
    });

    // Clipped vector layers: graticule, valleys, overlays, routes.
    let mut clipped = Vec::new();
    let grat = if style.graticule {
        graticule(terrain, &frame)
    } else {
        None
    };
    if let Some(g) = &grat {
        for l in &g.lines {
            clipped.push(Element::Path {
                points: l.clone(),
                closed: false,
                fill: None,
                stroke: Some(Stroke::new(Color::rgba(theme.graticule, 0.55), 0.9)),
            });
        }
    }
    map_layers(
        &mut clipped,
        scene,
        &frame,
        show_valleys && !style.valley_cells,
        theme,
    );
    fig.push(Element::Clip {
        rect: (fx, fy, fw, fh),
        children: clipped,
    });
    fig.rect(fx, fy, fw, fh, None, Some(Stroke::new(theme.frame, 1.0)));
    if let Some(g) = grat {
        for (x, s) in g.bottom {
            fig.line(
                vec![(x, fy + fh), (x, fy + fh + 4.0)],
                Stroke::new(theme.frame, 1.0),
            );
            fig.text(
                Text::new(s, x, fy + fh + 6.0, ts, theme.muted_text)
                    .anchored(Anchor::Middle, VAlign::Top),
            );
        }
        for (y, s) in g.left {
            fig.line(vec![(fx - 4.0, y), (fx, y)], Stroke::new(theme.frame, 1.0));
            fig.text(
                Text::new(s, fx - 6.0, y, ts, theme.muted_text)
                    .anchored(Anchor::End, VAlign::Middle),
            );
        }
    }

    // Markers on top of everything in the map.
    let o = &scene.overlays;
    let inside = |p: (f32, f32)| p.0 >= fx && p.1 >= fy && p.0 <= fx + fw && p.1 <= fy + fh;
    for t in &o.threats {
        let p = frame.px32(t.x, t.y);
        if inside(p) {
            furniture::marker(
                &mut fig,
                MarkerShape::Triangle,
                p.0,
                p.1,
                7.0,
                theme.threat,
                theme.text,
            );
            if !t.label.is_empty() {
                fig.text(
                    Text::new(&t.label, p.0 + 10.0, p.1, ts, theme.text)
                        .anchored(Anchor::Start, VAlign::Middle)
                        .halo(theme.background, 2.0),
                );
            }
        }
    }
    for (i, v) in o.via_points.iter().enumerate() {
        let p = frame.px32(v.0, v.1);
        if inside(p) {
            furniture::marker(
                &mut fig,
                MarkerShape::Diamond,
                p.0,
                p.1,
                7.0,
                theme.via,
                theme.text,
            );
            fig.text(
                Text::new(format!("{}", i + 1), p.0 + 9.0, p.1 - 6.0, ts, theme.text)
                    .anchored(Anchor::Start, VAlign::Middle)
                    .bold()
                    .halo(theme.background, 2.0),
            );
        }
    }
    if style.endpoints {
        let (sx, sy) = frame.px32(scene.start.0, scene.start.1);
        furniture::marker(
            &mut fig,
            MarkerShape::Circle,
            sx,
            sy,
            7.0,
            theme.start,
            theme.text,
        );
        let (gx, gy) = frame.px32(scene.goal.0, scene.goal.1);
        furniture::marker(
            &mut fig,
            MarkerShape::Star,
            gx,
            gy,
            8.5,
            theme.goal,
            theme.text,
        );
    }

    // Furniture.
    furniture::scale_bar(
        &mut fig,
        fx + 10.0,
        fy + fh - 10.0,
        frame.px_per_m,
        (fw * 0.3).max(40.0),
        theme,
    );
    if fw >= 120.0 && fh >= 120.0 {
        let (cxm, cym) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        furniture::north_arrow(
            &mut fig,
            fx + fw - 30.0,
            fy + 36.0,
            38.0,
            north_angle(terrain, cxm, cym),
            theme,
        );
    }
    let px = fx + fw + GAP;
    let ramp = |t: f64| theme.ramp.at(t);
    furniture::colorbar(
        &mut fig,
        px,
        fy,
        BAR_W,
        bar_h,
        lo,
        hi,
        "Elevation (m)",
        ramp,
        theme,
    );
    furniture::legend(&mut fig, px, fy + cb_h + GAP, &items, None, theme);
    Ok(fig)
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

    #[test]
    fn valley_cells_chain_into_few_polylines() {
        // An L-shaped line and a separate diagonal.
        let mut g = Grid::from_fn(20, 20, |_, _| false);
        for c in 2..15 {
            *g.at_mut(c, 5) = true;
        }
        for r in 5..12 {
            *g.at_mut(14, r) = true;
        }
        for k in 0..5 {
            *g.at_mut(2 + k, 12 + k) = true;
        }
        let lines = valley_polylines(&g, (0, 0, 20, 20));
        assert_eq!(lines.len(), 2, "{lines:?}");
        let cells: usize = lines.iter().map(|l| l.len()).sum();
        assert_eq!(cells, 13 + 6 + 5);
    }

    #[test]
    fn chaikin_smooths_stairs_and_keeps_ends() {
        // A staircase of unit steps: every corner turns by 90°.
        let stairs: Vec<(f32, f32)> = (0..9)
            .map(|i| ((i / 2 + i % 2) as f32, (i / 2) as f32))
            .collect();
        let max_turn = |p: &[(f32, f32)]| {
            p.windows(3)
                .map(|w| {
                    let a = (w[1].1 - w[0].1).atan2(w[1].0 - w[0].0);
                    let b = (w[2].1 - w[1].1).atan2(w[2].0 - w[1].0);
                    let d = (b - a).abs();
                    d.min(std::f32::consts::TAU - d)
                })
                .fold(0.0_f32, f32::max)
        };
        let smooth = chaikin(&stairs, 2);
        assert_eq!(smooth.first(), stairs.first());
        assert_eq!(smooth.last(), stairs.last());
        assert!(max_turn(&stairs) > 1.5);
        assert!(max_turn(&smooth) < 0.5, "{}", max_turn(&smooth));
        // Every smoothed point stays within half a cell of the original chain's points.
        for p in &smooth {
            let d = stairs
                .iter()
                .map(|q| (p.0 - q.0).hypot(p.1 - q.1))
                .fold(f32::MAX, f32::min);
            assert!(d <= 0.75, "{p:?} is {d} from the chain");
        }
        assert_eq!(chaikin(&stairs[..2], 3), stairs[..2].to_vec());
    }

    #[test]
    fn angles_and_steps() {
        assert_eq!(format_angle(34.3333333, 'N', 'S'), "34°20′N");
        assert_eq!(format_angle(-118.0, 'E', 'W'), "118°W");
        assert_eq!(graticule_step(0.33), 5.0 / 60.0);
        assert_eq!(graticule_step(1.0), 10.0 / 60.0);
    }
}
