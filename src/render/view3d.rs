//! The 3D perspective view: the terrain as a shaded block diagram with the routes flown above
//! it, altitude drop lines and ground tracks (cf. the paper's Figures 9–15 (b)).
//!
//! # Method
//! A small software rasteriser. The terrain is subsampled to at most
//! [`View3dStyle::max_quads`] quads per side (every k-th cell, so a 1201² tile becomes about
//! 300² quads) and lifted by a vertical exaggeration (automatic by default: relief shown as about
//! a seventh of the horizontal extent, clamped to 1–8; no-fly vertices are filled from
//! their neighbours and drawn grey). Vertices are lit by Lambert's law on the
//! exaggerated mesh normals with the theme's sun and coloured by the hypsometric ramp
//! (valley vertices tinted red), then triangles are filled with Gouraud colours and a z-buffer.
//! Skirts down to a base plane close the block. The camera sits at
//! [`View3dStyle::view_azimuth_deg`] (compass bearing from the terrain centre to the camera;
//! the default 202.5° is SSW) and [`View3dStyle::view_elevation_deg`] above the horizon, at
//! 1.8 horizontal diagonals, with a pinhole projection fitted to the viewport.
//! Routes are 3D polylines depth-tested against the z-buffer (a small tolerance keeps lines
//! lying on the surface visible); hidden parts are drawn faint and dashed. Drop lines from the
//! route to the ground every few hundred metres show the flight height.
//!
//! Units: workspace metres; altitudes MSL in metres; angles in degrees at the interface.

use super::colormap::{mix, scale, shade};
use super::draw::{self, MarkerShape, Stroke};
use super::image::{Image, Rgb};
use super::legend::{self, LegendItem, Symbol};
use super::style::{RenderError, Theme, check_size};
use crate::plan::Route;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Options of the 3D view.
#[derive(Debug, Clone, PartialEq)]
pub struct View3dStyle {
    /// The shared look.
    pub theme: Theme,
    /// Title; `None` gives "3D view of `name`" (the terrain's name).
    pub title: Option<String>,
    /// Subtitle; `None` describes the camera and exaggeration.
    pub subtitle: Option<String>,
    /// Picture width in pixels.
    pub width_px: usize,
    /// Picture height in pixels.
    pub height_px: usize,
    /// Compass bearing (degrees) from the terrain centre to the camera (202.5 = SSW).
    pub view_azimuth_deg: f64,
    /// Camera elevation above the horizon (degrees).
    pub view_elevation_deg: f64,
    /// Vertical exaggeration; `None` chooses one from the relief.
    pub vertical_exaggeration: Option<f64>,
    /// Largest number of terrain quads per side (the grid is subsampled to fit).
    pub max_quads: usize,
    /// About this many altitude drop lines per route (0 for none).
    pub drop_lines: usize,
    /// Tint valley cells (when a valley map is given).
    pub show_valleys: bool,
}

impl Default for View3dStyle {
    fn default() -> Self {
        Self {
            theme: Theme::default(),
            title: None,
            subtitle: None,
            width_px: 1200,
            height_px: 800,
            view_azimuth_deg: 202.5,
            view_elevation_deg: 35.0,
            vertical_exaggeration: None,
            max_quads: 300,
            drop_lines: 40,
            show_valleys: true,
        }
    }
}

impl View3dStyle {
    /// Checks sizes, angles and the theme.
    pub fn validate(&self) -> Result<(), RenderError> {
        self.theme.validate()?;
        check_size("the 3D view", self.width_px, self.height_px)?;
        if !(self.view_elevation_deg.is_finite()
            && self.view_elevation_deg >= 5.0
            && self.view_elevation_deg <= 89.0)
        {
            return Err(RenderError::InvalidParameter(format!(
                "view_elevation_deg must be in [5, 89], got {}",
                self.view_elevation_deg
            )));
        }
        if !self.view_azimuth_deg.is_finite() {
            return Err(RenderError::InvalidParameter(format!(
                "view_azimuth_deg must be finite, got {}",
                self.view_azimuth_deg
            )));
        }
        if let Some(e) = self.vertical_exaggeration
            && !(e.is_finite() && e > 0.0 && e <= 100.0)
        {
            return Err(RenderError::InvalidParameter(format!(
                "vertical_exaggeration must be in (0, 100], got {e}"
            )));
        }
        if !(2..=2000).contains(&self.max_quads) {
            return Err(RenderError::InvalidParameter(format!(
                "max_quads must be in [2, 2000], got {}",
                self.max_quads
            )));
        }
        if self.drop_lines > 10_000 {
            return Err(RenderError::InvalidParameter(format!(
                "drop_lines must be at most 10000, got {}",
                self.drop_lines
            )));
        }
        Ok(())
    }
}

/// The 16-point compass name of a bearing in degrees.
fn compass_name(deg: f64) -> &'static str {
    const N: [&str; 16] = [
        "N", "NNE", "NE", "ENE", "E", "ESE", "SE", "SSE", "S", "SSW", "SW", "WSW", "W", "WNW",
        "NW", "NNW",
    ];
    N[((deg.rem_euclid(360.0) / 22.5).round() as usize) % 16]
}

/// The automatic vertical exaggeration for `terrain`.
pub fn auto_exaggeration(terrain: &Terrain) -> f64 {
    let (lo, hi) = terrain.elevation_range();
    let (ew, eh) = terrain.extent();
    let relief = hi - lo;
    if relief.is_nan() || relief <= 1.0 {
        return 1.0;
    }
    (0.15 * ew.max(eh) / relief).clamp(1.0, 8.0)
}

type V3 = [f64; 3];

#[inline]
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        a
    }
}

/// Pinhole camera plus the screen fit.
#[derive(Debug, Clone, Copy)]
struct Camera {
    eye: V3,
    fwd: V3,
    right: V3,
    up: V3,
    // screen = (ox + k * u, oy - k * v)
    k: f64,
    ox: f64,
    oy: f64,
}

impl Camera {
    /// `(u, v, depth)` before the screen fit.
    #[inline]
    fn view(&self, p: V3) -> (f64, f64, f64) {
        let d = sub(p, self.eye);
        let depth = dot(d, self.fwd).max(1e-6);
        (dot(d, self.right) / depth, dot(d, self.up) / depth, depth)
    }

    /// Screen `(x, y, depth)`.
    #[inline]
    fn project(&self, p: V3) -> (f64, f64, f64) {
        let (u, v, d) = self.view(p);
        (self.ox + self.k * u, self.oy - self.k * v, d)
    }
}

/// Depth buffer the size of the picture.
struct ZBuffer {
    w: usize,
    h: usize,
    z: Vec<f32>,
}

impl ZBuffer {
    #[inline]
    fn at(&self, x: i64, y: i64) -> f32 {
        if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
            f32::INFINITY
        } else {
            self.z[y as usize * self.w + x as usize]
        }
    }
}

/// Fills a Gouraud-shaded triangle with a depth test.
fn fill_triangle(img: &mut Image, zb: &mut ZBuffer, p: [(f64, f64, f64); 3], c: [Rgb; 3]) {
    let (x0, y0, x1, y1) = (
        p.iter().map(|q| q.0).fold(f64::MAX, f64::min),
        p.iter().map(|q| q.1).fold(f64::MAX, f64::min),
        p.iter().map(|q| q.0).fold(f64::MIN, f64::max),
        p.iter().map(|q| q.1).fold(f64::MIN, f64::max),
    );
    let bx0 = (x0.floor().max(0.0)) as i64;
    let by0 = (y0.floor().max(0.0)) as i64;
    let bx1 = (x1.ceil().min(zb.w as f64 - 1.0)) as i64;
    let by1 = (y1.ceil().min(zb.h as f64 - 1.0)) as i64;
    let area = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
    if area.abs() < 1e-12 {
        return;
    }
    let inv = 1.0 / area;
    for y in by0..=by1 {
        let fy = y as f64 + 0.5;
        for x in bx0..=bx1 {
            let fx = x as f64 + 0.5;
            let w0 = ((p[1].0 - fx) * (p[2].1 - fy) - (p[2].0 - fx) * (p[1].1 - fy)) * inv;
            let w1 = ((p[2].0 - fx) * (p[0].1 - fy) - (p[0].0 - fx) * (p[2].1 - fy)) * inv;
            let w2 = 1.0 - w0 - w1;
            if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                continue;
            }
            let d = (w0 * p[0].2 + w1 * p[1].2 + w2 * p[2].2) as f32;
            let k = y as usize * zb.w + x as usize;
            if d < zb.z[k] {
                zb.z[k] = d;
                let mut col = [0u8; 3];
                for (ch, out) in col.iter_mut().enumerate() {
                    *out = (w0 * f64::from(c[0][ch])
                        + w1 * f64::from(c[1][ch])
                        + w2 * f64::from(c[2][ch]))
                    .round()
                    .clamp(0.0, 255.0) as u8;
                }
                img.put(x, y, col);
            }
        }
    }
}

/// Draws the 3D view of `routes` over `terrain`.
pub fn render_view3d(
    terrain: &Terrain,
    valleys: Option<&ValleyMap>,
    routes: &[(&str, &Route)],
    start: (f64, f64),
    goal: (f64, f64),
    style: &View3dStyle,
) -> Result<Image, RenderError> {
    style.validate()?;
    super::style::check_scene(terrain, valleys, start, goal)?;
    let theme = &style.theme;
    let (lo, hi) = terrain.elevation_range();
    let relief = (hi - lo).max(1.0);
    let exag = style
        .vertical_exaggeration
        .unwrap_or_else(|| auto_exaggeration(terrain));
    let (ew, eh) = terrain.extent();
    let (cxm, cym) = (ew / 2.0, eh / 2.0);
    let world = |x: f64, y: f64, z: f64| -> V3 { [x - cxm, y - cym, (z - lo) * exag] };
    let base_z = -0.12 * relief * exag;

    // Subsampled lattice: columns/rows at multiples of k, plus the last one.
    let (gw, gh) = (terrain.width(), terrain.height());
    let k = gw.max(gh).div_ceil(style.max_quads).max(1);
    let lattice = |n: usize| -> Vec<usize> {
        let mut v: Vec<usize> = (0..n).step_by(k).collect();
        if *v.last().unwrap_or(&0) != n - 1 {
            v.push(n - 1);
        }
        v
    };
    let cols = lattice(gw);
    let rows = lattice(gh);
    let (nc, nr) = (cols.len(), rows.len());
    let elev = terrain.elevation();
    let mut pos = vec![[f64::NAN; 3]; nc * nr];
    for (j, &r) in rows.iter().enumerate() {
        for (i, &c) in cols.iter().enumerate() {
            let z = f64::from(*elev.at(c, r));
            let (x, y) = terrain.cell_center(c, r);
            pos[j * nc + i] = world(x, y, z);
        }
    }

    // No-fly vertices: fill their height from valid neighbours (a few diffusion passes, then the
    // lowest elevation) so the block has no holes; they keep the no-fly colour.
    let void: Vec<bool> = pos.iter().map(|p| !p[2].is_finite()).collect();
    if void.iter().any(|&v| v) {
        for _ in 0..64 {
            let mut changed = false;
            let snapshot: Vec<f64> = pos.iter().map(|p| p[2]).collect();
            for j in 0..nr {
                for i in 0..nc {
                    let q = j * nc + i;
                    if snapshot[q].is_finite() {
                        continue;
                    }
                    let mut sum = 0.0;
                    let mut n = 0.0;
                    for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                        let (ii, jj) = (i as i64 + di, j as i64 + dj);
                        if ii >= 0 && jj >= 0 && (ii as usize) < nc && (jj as usize) < nr {
                            let z = snapshot[jj as usize * nc + ii as usize];
                            if z.is_finite() {
                                sum += z;
                                n += 1.0;
                            }
                        }
                    }
                    if n > 0.0 {
                        pos[q][2] = sum / n;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        for p in pos.iter_mut().filter(|p| !p[2].is_finite()) {
            p[2] = 0.0;
        }
    }

    // Camera.
    let az = style.view_azimuth_deg.to_radians();
    let el = style.view_elevation_deg.to_radians();
    let to_cam = [el.cos() * az.sin(), el.cos() * az.cos(), el.sin()];
    let diag = ew.hypot(eh);
    let target = [0.0, 0.0, 0.35 * relief * exag];
    let eye = [
        target[0] + 1.8 * diag * to_cam[0],
        target[1] + 1.8 * diag * to_cam[1],
        target[2] + 1.8 * diag * to_cam[2],
    ];
    let fwd = norm([-to_cam[0], -to_cam[1], -to_cam[2]]);
    let right = norm(cross(fwd, [0.0, 0.0, 1.0]));
    let up = cross(right, fwd);
    let mut cam = Camera {
        eye,
        fwd,
        right,
        up,
        k: 1.0,
        ox: 0.0,
        oy: 0.0,
    };

    // Layout: title, viewport on the left, colour bar and legend on the right.
    let show_valleys = style.show_valleys && valleys.is_some();
    let mut items = legend::route_items(routes, theme);
    if style.drop_lines > 0 && !routes.is_empty() {
        items.push(LegendItem::new(
            "Height above ground",
            Symbol::Line {
                color: theme.muted_text,
                width_px: 1.0,
                dash: None,
            },
        ));
        items.push(LegendItem::new(
            "Hidden by terrain",
            Symbol::Line {
                color: theme.muted_text,
                width_px: 2.0,
                dash: Some((6.0, 4.0)),
            },
        ));
    }
    items.extend(legend::endpoint_items(theme));
    if show_valleys {
        items.push(LegendItem::new("Valley cells", Symbol::Dots(theme.valley)));
    }
    let (leg_w, leg_h) = legend::legend_size(&items, None, theme);
    let cb_w = legend::colorbar_width(lo, hi, 18, "Elevation", theme);
    let panel_w = leg_w.max(cb_w) as f64;
    let m = theme.margin_px as f64;
    let header = legend::title_height(theme, true) as f64;
    let (w, h) = (style.width_px, style.height_px);
    let vp = (
        m,
        header,
        (w as f64 - 2.0 * m - 24.0 - panel_w).max(32.0),
        (h as f64 - header - m).max(32.0),
    );

    // Fit the projection of the block (terrain, base corners, routes) into the viewport.
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    let mut fit = |p: V3| {
        if p.iter().all(|c| c.is_finite()) {
            let (u, v, _) = cam.view(p);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
    };
    for p in &pos {
        fit(*p);
    }
    for (x, y) in [(0.0, 0.0), (ew, 0.0), (0.0, eh), (ew, eh)] {
        fit([x - cxm, y - cym, base_z]);
    }
    for (_, r) in routes {
        for s in &r.samples {
            fit(world(s.x, s.y, s.z));
        }
    }
    cam.k = ((vp.2 - 8.0) / (u1 - u0).max(1e-12)).min((vp.3 - 8.0) / (v1 - v0).max(1e-12));
    cam.ox = vp.0 + vp.2 / 2.0 - cam.k * (u0 + u1) / 2.0;
    cam.oy = vp.1 + vp.3 / 2.0 + cam.k * (v0 + v1) / 2.0;

    let mut img = Image::new(w, h, theme.background);
    // A soft sky gradient behind the block.
    for y in vp.1 as i64..(vp.1 + vp.3) as i64 {
        let t = (y as f64 - vp.1) / vp.3;
        let c = mix([214, 228, 242], theme.background, t.clamp(0.0, 1.0));
        draw::fill_rect(&mut img, vp.0 as i64, y, vp.2 as i64, 1, c, 1.0);
    }
    let mut zb = ZBuffer {
        w,
        h,
        z: vec![f32::INFINITY; w * h],
    };

    // Vertex colours: ramp x Lambert on the exaggerated mesh, valley tint.
    let sun_az = theme.sun_azimuth_deg.to_radians();
    let sun_el = theme.sun_altitude_deg.to_radians();
    let sun = [
        sun_el.cos() * sun_az.sin(),
        sun_el.cos() * sun_az.cos(),
        sun_el.sin(),
    ];
    let flat = sun_el.sin();
    let lut = theme.ramp.table(1024);
    let valley_block = |i: usize, j: usize| -> bool {
        let Some(v) = valleys.filter(|_| show_valleys) else {
            return false;
        };
        let mask = v.mask();
        let (c, r) = (cols[i], rows[j]);
        let half = k / 2;
        for rr in r.saturating_sub(half)..(r + half + 1).min(gh) {
            for cc in c.saturating_sub(half)..(c + half + 1).min(gw) {
                if *mask.at(cc, rr) {
                    return true;
                }
            }
        }
        false
    };
    let mut colors = vec![theme.no_fly; nc * nr];
    for j in 0..nr {
        for i in 0..nc {
            let p = pos[j * nc + i];
            if void[j * nc + i] {
                continue;
            }
            let at = |ii: usize, jj: usize| {
                let q = pos[jj * nc + ii];
                if q[2].is_finite() { q } else { p }
            };
            let (il, ir) = (i.saturating_sub(1), (i + 1).min(nc - 1));
            let (jn, js) = (j.saturating_sub(1), (j + 1).min(nr - 1));
            let dx = sub(at(ir, j), at(il, j));
            let dy = sub(at(i, jn), at(i, js));
            let n = norm(cross(dx, dy));
            let lit = dot(n, sun).max(0.0);
            let t = ((p[2] / exag) / relief).clamp(0.0, 1.0);
            let mut c = shade(
                lut[(t * 1023.0).round() as usize],
                lit,
                flat,
                theme.relief_strength,
            );
            if valley_block(i, j) {
                c = mix(c, theme.valley, 0.75);
            }
            colors[j * nc + i] = c;
        }
    }
    let proj: Vec<(f64, f64, f64)> = pos.iter().map(|p| cam.project(*p)).collect();
    for j in 0..nr - 1 {
        for i in 0..nc - 1 {
            let a = j * nc + i;
            let (b, c, d) = (a + 1, a + nc, a + nc + 1);
            for tri in [[a, b, c], [b, d, c]] {
                if tri.iter().all(|&q| pos[q][2].is_finite()) {
                    fill_triangle(
                        &mut img,
                        &mut zb,
                        [proj[tri[0]], proj[tri[1]], proj[tri[2]]],
                        [colors[tri[0]], colors[tri[1]], colors[tri[2]]],
                    );
                }
            }
        }
    }
    // Skirts around the block, lit by their outward normals.
    let skirt = [172, 150, 124];
    let sides: [(Vec<usize>, V3); 4] = [
        ((0..nc).collect(), [0.0, 1.0, 0.0]), // north edge
        (((nr - 1) * nc..nr * nc).collect(), [0.0, -1.0, 0.0]), // south
        ((0..nr).map(|j| j * nc).collect(), [-1.0, 0.0, 0.0]), // west
        ((0..nr).map(|j| j * nc + nc - 1).collect(), [1.0, 0.0, 0.0]), // east
    ];
    for (idx, n) in sides {
        let c = scale(skirt, 0.7 + 0.3 * dot(n, sun).max(0.0));
        for w2 in idx.windows(2) {
            let (p, q) = (pos[w2[0]], pos[w2[1]]);
            if !(p[2].is_finite() && q[2].is_finite()) {
                continue;
            }
            let pb = cam.project([p[0], p[1], base_z]);
            let qb = cam.project([q[0], q[1], base_z]);
            let (pt, qt) = (proj[w2[0]], proj[w2[1]]);
            fill_triangle(&mut img, &mut zb, [pt, qt, pb], [c, c, c]);
            fill_triangle(&mut img, &mut zb, [qt, qb, pb], [c, c, c]);
        }
    }

    // Routes: hidden parts faint and dashed, then ground tracks, drop lines, visible lines.
    let tol = (1.8 * diag * 0.004) as f32;
    for (ri, (_, route)) in routes.iter().enumerate().rev() {
        if route.samples.is_empty() {
            continue;
        }
        let color = theme.route_color(ri);
        let air: Vec<(f64, f64, f64)> = route
            .samples
            .iter()
            .map(|s| cam.project(world(s.x, s.y, s.z)))
            .collect();
        let ground: Vec<(f64, f64, f64)> = route
            .samples
            .iter()
            .map(|s| {
                let z = terrain.elevation_at(s.x, s.y).unwrap_or(s.terrain);
                cam.project(world(s.x, s.y, z))
            })
            .collect();
        let xy =
            |v: &[(f64, f64, f64)]| -> Vec<(f64, f64)> { v.iter().map(|p| (p.0, p.1)).collect() };
        let depth_at = |v: &[(f64, f64, f64)], seg: usize, t: f64| -> f32 {
            let b = (seg + 1).min(v.len() - 1);
            (v[seg].2 * (1.0 - t) + v[b].2 * t) as f32
        };
        let (air_xy, ground_xy) = (xy(&air), xy(&ground));
        draw::polyline_where(
            &mut img,
            &air_xy,
            &Stroke::solid(color, 2.0).with_alpha(0.55).dashed(6.0, 4.0),
            |x, y, seg, t| depth_at(&air, seg, t) > zb.at(x, y) + tol,
        );
        draw::polyline_where(
            &mut img,
            &ground_xy,
            &Stroke::solid([40, 40, 40], 1.5).with_alpha(0.45),
            |x, y, seg, t| depth_at(&ground, seg, t) <= zb.at(x, y) + tol,
        );
        if style.drop_lines > 0 {
            let len = route.samples.last().map_or(0.0, |s| s.s);
            let spacing = (len / style.drop_lines as f64).max(1e-9);
            let mut next = 0.0;
            for (i, s) in route.samples.iter().enumerate() {
                if s.s + 1e-9 < next {
                    continue;
                }
                next = s.s + spacing;
                let (a, b) = (air[i], ground[i]);
                draw::polyline_where(
                    &mut img,
                    &[(a.0, a.1), (b.0, b.1)],
                    &Stroke::solid(scale(color, 0.6), 1.0).with_alpha(0.8),
                    |x, y, _, t| ((a.2 * (1.0 - t) + b.2 * t) as f32) <= zb.at(x, y) + tol,
                );
            }
        }
        let visible =
            |x: i64, y: i64, seg: usize, t: f64| depth_at(&air, seg, t) <= zb.at(x, y) + tol;
        draw::polyline_where(
            &mut img,
            &air_xy,
            &Stroke::solid(theme.route_halo, theme.route_width_px + 2.0).with_alpha(0.85),
            visible,
        );
        draw::polyline_where(
            &mut img,
            &air_xy,
            &Stroke::solid(color, theme.route_width_px),
            visible,
        );
    }

    // Start and goal on the ground, with a pin up to the first/last route point.
    for (p, shape, fill, end) in [
        (start, MarkerShape::Circle, theme.start, false),
        (goal, MarkerShape::Star, theme.goal, true),
    ] {
        let gz = terrain.elevation_at(p.0, p.1).unwrap_or(lo);
        let (gx, gy, _) = cam.project(world(p.0, p.1, gz));
        let top_z = routes
            .first()
            .and_then(|(_, r)| {
                if end {
                    r.samples.last()
                } else {
                    r.samples.first()
                }
            })
            .map_or(gz, |s| s.z.max(gz));
        let (tx, ty, _) = cam.project(world(p.0, p.1, top_z));
        draw::line(
            &mut img,
            (gx, gy),
            (tx, ty),
            &Stroke::solid(theme.text, 1.5),
        );
        let r = if shape == MarkerShape::Star { 9.0 } else { 7.0 };
        draw::marker(&mut img, shape, tx, ty, r, fill, theme.text);
    }

    // Title, colour bar, legend.
    let title = style
        .title
        .clone()
        .unwrap_or_else(|| format!("3D view of {}", terrain.name));
    let subtitle = style.subtitle.clone().unwrap_or_else(|| {
        format!(
            "Seen from the {} at {:.0}° elevation, vertical exaggeration ×{:.1}",
            compass_name(style.view_azimuth_deg),
            style.view_elevation_deg,
            exag
        )
    });
    legend::draw_title(&mut img, &title, Some(&subtitle), theme);
    let px = vp.0 + vp.2 + 24.0;
    let bar_h = (vp.3 * 0.4).clamp(100.0, 280.0);
    legend::draw_colorbar(
        &mut img,
        px,
        vp.1,
        18,
        bar_h as usize,
        lo,
        hi,
        "Elevation",
        theme,
    );
    let cb_h = bar_h + super::text::text_height(theme.label_scale) + 16.0;
    if vp.1 + cb_h + 24.0 + leg_h as f64 <= h as f64 {
        legend::draw_legend(&mut img, px, vp.1 + cb_h + 24.0, &items, None, theme);
    } else {
        legend::draw_legend(&mut img, px, vp.1, &items, None, theme);
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compass_names() {
        assert_eq!(compass_name(0.0), "N");
        assert_eq!(compass_name(202.5), "SSW");
        assert_eq!(compass_name(359.0), "N");
        assert_eq!(compass_name(-90.0), "W");
    }

    #[test]
    fn triangles_respect_depth() {
        let mut img = Image::new(20, 20, [0, 0, 0]);
        let mut zb = ZBuffer {
            w: 20,
            h: 20,
            z: vec![f32::INFINITY; 400],
        };
        let near = [(0.0, 0.0, 1.0), (20.0, 0.0, 1.0), (0.0, 20.0, 1.0)];
        let far = [(0.0, 0.0, 2.0), (20.0, 0.0, 2.0), (0.0, 20.0, 2.0)];
        fill_triangle(&mut img, &mut zb, near, [[255, 0, 0]; 3]);
        fill_triangle(&mut img, &mut zb, far, [[0, 255, 0]; 3]);
        assert_eq!(img.get(3, 3), Some([255, 0, 0]));
        assert_eq!(img.get(18, 18), Some([0, 0, 0]));
    }

    #[test]
    fn exaggeration_follows_relief() {
        let flat = Terrain::from_fn(50, 50, 100.0, "f", |x, _| x * 0.01).unwrap();
        let steep = Terrain::from_fn(50, 50, 100.0, "s", |x, _| x * 0.5).unwrap();
        assert!(auto_exaggeration(&flat) > auto_exaggeration(&steep));
        assert!(auto_exaggeration(&steep) >= 1.0);
    }
}
