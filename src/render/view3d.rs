//! The 3D perspective view (cf. the paper's Figures 9–15 (b)): the terrain of the map's window
//! as a shaded block diagram, the routes flown above it with their ground shadows and altitude
//! drop lines, parts hidden by terrain drawn dashed and faint; the camera is chosen to see the
//! routes and the vertical exaggeration is stated.
//!
//! # Method
//! The terrain inside [`Scene::window`] is subsampled to at most [`View3dStyle::max_quads`]
//! quads per side and lifted by a vertical exaggeration (automatic by default: the window's
//! relief shown as about a seventh of its horizontal extent, clamped to 1–8; no-fly vertices
//! are filled from their neighbours and drawn grey). Vertices are lit by Lambert's law on the
//! exaggerated mesh normals and coloured by the hypsometric ramp (valley vertices lightly
//! tinted), and triangles are filled with Gouraud colours into a z-buffer: this small
//! rasteriser is the domain part (tiny-skia has no depth test); its image goes into the
//! [`Figure`] as a raster and everything on top is vector.
//!
//! Camera: unless [`View3dStyle::view_azimuth_deg`] is given, twelve bearings (every 30°) are
//! tried on a coarse z-buffer and the one hiding the least of the routes wins, with a small
//! preference for looking across the start–goal line (the route spans the picture) and for the
//! default south-south-west (slopes lit by the north-west sun face the camera). When more
//! than 5 % of the routes stay hidden, steeper elevations (50°, 65°) are tried as well. The camera
//! sits at 1.8 window diagonals; the pinhole projection is fitted to the viewport.
//!
//! Routes: each route is resampled every ~2 pixels on screen and each point is depth-tested
//! against the z-buffer (a small tolerance keeps lines lying on the surface visible); runs of
//! visible points become solid lines over a white halo, hidden runs dashed faint lines. The
//! ground shadow (the route's track on the terrain) and drop lines every few hundred metres
//! show the height above ground.
//!
//! Units: workspace metres; altitudes MSL in metres; angles in degrees at the interface.

use std::sync::Arc;

use rayon::prelude::*;

use super::colormap::{mix, round_u8, scale, shade};
use super::figure::{Anchor, Color, Element, Figure, Raster, Stroke, Text, VAlign};
use super::furniture::{self, LegendItem, MarkerShape};
use super::image::Rgb;
use super::map2d::window_cells;
use super::scene::Scene;
use super::style::{RenderError, Theme, check_size};
use crate::terrain::Terrain;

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
    /// Compass bearing (degrees) from the terrain centre to the camera; `None` lets
    /// [`View3dStyle::auto_camera`] choose it (202.5° = SSW without).
    pub view_azimuth_deg: Option<f64>,
    /// Camera elevation above the horizon (degrees); with [`View3dStyle::auto_camera`] the
    /// lowest one tried (steeper ones are tried when the routes stay hidden).
    pub view_elevation_deg: f64,
    /// Choose the camera to see the routes: the bearing unless [`View3dStyle::view_azimuth_deg`]
    /// is given, and a steeper elevation when needed. Without it the camera is fixed (bearing
    /// 202.5° unless given).
    pub auto_camera: bool,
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
            view_azimuth_deg: None,
            view_elevation_deg: 35.0,
            auto_camera: true,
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
        if !(self.view_elevation_deg.is_finite() && (5.0..=89.0).contains(&self.view_elevation_deg))
        {
            return Err(RenderError::InvalidParameter(format!(
                "view_elevation_deg must be in [5, 89], got {}",
                self.view_elevation_deg
            )));
        }
        if let Some(a) = self.view_azimuth_deg
            && !a.is_finite()
        {
            return Err(RenderError::InvalidParameter(format!(
                "view_azimuth_deg must be finite, got {a}"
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
pub fn compass_name(deg: f64) -> &'static str {
    const N: [&str; 16] = [
        "N", "NNE", "NE", "ENE", "E", "ESE", "SE", "SSE", "S", "SSW", "SW", "WSW", "W", "WNW",
        "NW", "NNW",
    ];
    N[((deg.rem_euclid(360.0) / 22.5).round() as usize) % 16]
}

/// The automatic vertical exaggeration for relief `relief_m` over a horizontal extent
/// `extent_m`: relief shown as about 0.15 of the extent, clamped to 1–8.
pub fn auto_exaggeration(relief_m: f64, extent_m: f64) -> f64 {
    if relief_m.is_nan() || relief_m <= 1.0 {
        return 1.0;
    }
    (0.15 * extent_m / relief_m).clamp(1.0, 8.0)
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
    k: f64,
    ox: f64,
    oy: f64,
}

impl Camera {
    fn looking(az_deg: f64, el_deg: f64, target: V3, dist: f64) -> Self {
        let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
        let to_cam = [el.cos() * az.sin(), el.cos() * az.cos(), el.sin()];
        let eye = [
            target[0] + dist * to_cam[0],
            target[1] + dist * to_cam[1],
            target[2] + dist * to_cam[2],
        ];
        let fwd = norm([-to_cam[0], -to_cam[1], -to_cam[2]]);
        let right = norm(cross(fwd, [0.0, 0.0, 1.0]));
        let up = cross(right, fwd);
        Self {
            eye,
            fwd,
            right,
            up,
            k: 1.0,
            ox: 0.0,
            oy: 0.0,
        }
    }

    #[inline]
    fn view(&self, p: V3) -> (f64, f64, f64) {
        let d = sub(p, self.eye);
        let depth = dot(d, self.fwd).max(1e-6);
        (dot(d, self.right) / depth, dot(d, self.up) / depth, depth)
    }

    #[inline]
    fn project(&self, p: V3) -> (f64, f64, f64) {
        let (u, v, d) = self.view(p);
        (self.ox + self.k * u, self.oy - self.k * v, d)
    }

    /// Fits the projections of `pts` into the viewport `(x, y, w, h)`.
    fn fit(&mut self, pts: impl Iterator<Item = V3>, vp: (f64, f64, f64, f64)) {
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in pts.filter(|p| p.iter().all(|c| c.is_finite())) {
            let (u, v, _) = self.view(p);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        if u0 > u1 {
            return;
        }
        self.k = ((vp.2 - 8.0) / (u1 - u0).max(1e-12)).min((vp.3 - 8.0) / (v1 - v0).max(1e-12));
        self.ox = vp.0 + vp.2 / 2.0 - self.k * (u0 + u1) / 2.0;
        self.oy = vp.1 + vp.3 / 2.0 + self.k * (v0 + v1) / 2.0;
    }
}

/// A colour buffer with its depth buffer.
struct Canvas {
    w: usize,
    h: usize,
    color: Vec<Rgb>,
    z: Vec<f32>,
}

impl Canvas {
    fn new(w: usize, h: usize, bg: Rgb) -> Self {
        Self {
            w,
            h,
            color: vec![bg; w * h],
            z: vec![f32::INFINITY; w * h],
        }
    }

    #[inline]
    fn depth(&self, x: f64, y: f64) -> f32 {
        if !(x >= 0.0 && y >= 0.0) || x as usize >= self.w || y as usize >= self.h {
            f32::INFINITY
        } else {
            self.z[y as usize * self.w + x as usize]
        }
    }

    /// Fills a Gouraud-shaded triangle with a depth test: pixel centres inside the triangle
    /// (edge functions evaluated incrementally along each row, the row's span clipped to the
    /// triangle before the loop).
    fn triangle(&mut self, p: [(f64, f64, f64); 3], c: [Rgb; 3]) {
        let (x0, y0, x1, y1) = (
            p[0].0.min(p[1].0).min(p[2].0),
            p[0].1.min(p[1].1).min(p[2].1),
            p[0].0.max(p[1].0).max(p[2].0),
            p[0].1.max(p[1].1).max(p[2].1),
        );
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        if x1 < 0.0 || y1 < 0.0 || x0 > self.w as f64 || y0 > self.h as f64 {
            return;
        }
        // Finite and within (-1, w + 1) here, so truncation is a floor after the clamp; the
        // libm floor/ceil calls were a visible share of rasterising the small triangles.
        let bx0 = x0.max(0.0) as i64;
        let by0 = y0.max(0.0) as i64;
        let bx1 = ((x1 + 1.0) as i64).min(self.w as i64 - 1);
        let by1 = ((y1 + 1.0) as i64).min(self.h as i64 - 1);
        let area = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
        if area.abs() < 1e-12 {
            return;
        }
        let inv = 1.0 / area;
        // Barycentric weights are affine in the pixel centre: w(x) = w(bx0) + x·dw/dx.
        let a0 = (p[1].1 - p[2].1) * inv;
        let a1 = (p[2].1 - p[0].1) * inv;
        let col = |k: usize| [f64::from(c[0][k]), f64::from(c[1][k]), f64::from(c[2][k])];
        let (cr, cg, cb) = (col(0), col(1), col(2));
        const EPS: f64 = -1e-9;
        for y in by0..=by1 {
            let fy = y as f64 + 0.5;
            let fx0 = bx0 as f64 + 0.5;
            let w0r = ((p[1].0 - fx0) * (p[2].1 - fy) - (p[2].0 - fx0) * (p[1].1 - fy)) * inv;
            let w1r = ((p[2].0 - fx0) * (p[0].1 - fy) - (p[0].0 - fx0) * (p[2].1 - fy)) * inv;
            // Clip the span to where all three weights can be ≥ 0 (each is affine in x).
            let (mut lo, mut hi) = (0.0_f64, (bx1 - bx0) as f64);
            for (w, a) in [(w0r, a0), (w1r, a1), (1.0 - w0r - w1r, -(a0 + a1))] {
                if a > 0.0 {
                    lo = lo.max((EPS - w) / a);
                } else if a < 0.0 {
                    hi = hi.min((EPS - w) / a);
                } else if w < EPS {
                    hi = -1.0;
                }
            }
            if lo.is_nan() || hi.is_nan() || lo > hi {
                continue;
            }
            // lo ≥ 0 and hi ≥ lo ≥ 0 here: truncation floors; the first index is lo rounded up.
            let i0 = {
                let t = lo as i64;
                if (t as f64) < lo { t + 1 } else { t }
            };
            let i1 = hi as i64;
            let row = y as usize * self.w;
            for i in i0.max(0)..=i1.min(bx1 - bx0) {
                let fi = i as f64;
                let w0 = w0r + a0 * fi;
                let w1 = w1r + a1 * fi;
                let w2 = 1.0 - w0 - w1;
                if w0 < EPS || w1 < EPS || w2 < EPS {
                    continue;
                }
                let d = (w0 * p[0].2 + w1 * p[1].2 + w2 * p[2].2) as f32;
                let k = row + (bx0 + i) as usize;
                if d < self.z[k] {
                    self.z[k] = d;
                    self.color[k] = [
                        round_u8(w0 * cr[0] + w1 * cr[1] + w2 * cr[2]),
                        round_u8(w0 * cg[0] + w1 * cg[1] + w2 * cg[2]),
                        round_u8(w0 * cb[0] + w1 * cb[1] + w2 * cb[2]),
                    ];
                }
            }
        }
    }
}

/// The subsampled terrain lattice of the window.
struct Mesh {
    cols: Vec<usize>,
    rows: Vec<usize>,
    pos: Vec<V3>,
    void: Vec<bool>,
    step: usize,
}

impl Mesh {
    fn build(
        terrain: &Terrain,
        cells: (usize, usize, usize, usize),
        max_quads: usize,
        world: &dyn Fn(f64, f64, f64) -> V3,
    ) -> Self {
        let (c0, r0, c1, r1) = cells;
        let k = (c1 - c0).max(r1 - r0).div_ceil(max_quads).max(1);
        let lattice = |a: usize, b: usize| -> Vec<usize> {
            let mut v: Vec<usize> = (a..b).step_by(k).collect();
            if *v.last().unwrap_or(&a) != b - 1 {
                v.push(b - 1);
            }
            v
        };
        let cols = lattice(c0, c1);
        let rows = lattice(r0, r1);
        let (nc, nr) = (cols.len(), rows.len());
        let elev = terrain.elevation();
        let mut pos = vec![[f64::NAN; 3]; nc * nr];
        for (j, &r) in rows.iter().enumerate() {
            for (i, &c) in cols.iter().enumerate() {
                let (x, y) = terrain.cell_center(c, r);
                pos[j * nc + i] = world(x, y, f64::from(*elev.at(c, r)));
            }
        }
        let void: Vec<bool> = pos.iter().map(|p| !p[2].is_finite()).collect();
        if void.iter().any(|&v| v) {
            // Fill no-fly heights from valid neighbours, then the base.
            for _ in 0..64 {
                let snap: Vec<f64> = pos.iter().map(|p| p[2]).collect();
                let mut changed = false;
                for j in 0..nr {
                    for i in 0..nc {
                        let q = j * nc + i;
                        if snap[q].is_finite() {
                            continue;
                        }
                        let (mut s, mut n) = (0.0, 0.0);
                        for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                            let (ii, jj) = (i as i64 + di, j as i64 + dj);
                            if ii >= 0 && jj >= 0 && (ii as usize) < nc && (jj as usize) < nr {
                                let z = snap[jj as usize * nc + ii as usize];
                                if z.is_finite() {
                                    s += z;
                                    n += 1.0;
                                }
                            }
                        }
                        if n > 0.0 {
                            pos[q][2] = s / n;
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
        Self {
            cols,
            rows,
            pos,
            void,
            step: k,
        }
    }

    fn nc(&self) -> usize {
        self.cols.len()
    }
    fn nr(&self) -> usize {
        self.rows.len()
    }

    /// Rasterises the mesh (and its skirts down to `base_z`) with per-vertex `colors`.
    fn draw(&self, cam: &Camera, canvas: &mut Canvas, colors: &[Rgb], base_z: f64, sun: V3) {
        let (nc, nr) = (self.nc(), self.nr());
        let proj: Vec<(f64, f64, f64)> = self.pos.iter().map(|p| cam.project(*p)).collect();
        for j in 0..nr.saturating_sub(1) {
            for i in 0..nc.saturating_sub(1) {
                let a = j * nc + i;
                let (b, c, d) = (a + 1, a + nc, a + nc + 1);
                for t in [[a, b, c], [b, d, c]] {
                    canvas.triangle(
                        [proj[t[0]], proj[t[1]], proj[t[2]]],
                        [colors[t[0]], colors[t[1]], colors[t[2]]],
                    );
                }
            }
        }
        let skirt = [172, 150, 124];
        let sides: [(Vec<usize>, V3); 4] = [
            ((0..nc).collect(), [0.0, 1.0, 0.0]),
            (((nr - 1) * nc..nr * nc).collect(), [0.0, -1.0, 0.0]),
            ((0..nr).map(|j| j * nc).collect(), [-1.0, 0.0, 0.0]),
            ((0..nr).map(|j| j * nc + nc - 1).collect(), [1.0, 0.0, 0.0]),
        ];
        for (idx, n) in sides {
            let c = scale(skirt, 0.7 + 0.3 * dot(n, sun).max(0.0));
            for w2 in idx.windows(2) {
                let (p, q) = (self.pos[w2[0]], self.pos[w2[1]]);
                let pb = cam.project([p[0], p[1], base_z]);
                let qb = cam.project([q[0], q[1], base_z]);
                let (pt, qt) = (proj[w2[0]], proj[w2[1]]);
                canvas.triangle([pt, qt, pb], [c, c, c]);
                canvas.triangle([qt, qb, pb], [c, c, c]);
            }
        }
    }
}

/// Route points (x, y, z MSL) of every route, at most `n` per route.
fn route_points(scene: &Scene<'_>, n: usize) -> Vec<(f64, f64, f64)> {
    let mut v = Vec::new();
    for (_, r) in scene.routes {
        let k = r.samples.len().div_ceil(n.max(1)).max(1);
        v.extend(r.samples.iter().step_by(k).map(|s| (s.x, s.y, s.z)));
    }
    v
}

/// Splits a screen polyline (x, y, depth) into runs, each `(visible, points)`, resampled every
/// ~2 px and depth-tested against `canvas` with tolerance `tol`.
fn visibility_runs(
    pts: &[(f64, f64, f64)],
    canvas: &Canvas,
    tol: f32,
) -> Vec<(bool, Vec<(f32, f32)>)> {
    let mut runs: Vec<(bool, Vec<(f32, f32)>)> = Vec::new();
    let mut push = |vis: bool, p: (f64, f64)| {
        let q = (p.0 as f32, p.1 as f32);
        match runs.last_mut() {
            Some((v, line)) if *v == vis => line.push(q),
            Some((_, line)) => {
                let last = *line.last().expect("runs are never empty");
                runs.push((vis, vec![last, q]));
            }
            None => runs.push((vis, vec![q])),
        }
    };
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = (len / 2.0).ceil().clamp(1.0, 4096.0) as usize;
        for i in 0..n {
            let t = i as f64 / n as f64;
            let (x, y, d) = (
                a.0 + t * (b.0 - a.0),
                a.1 + t * (b.1 - a.1),
                a.2 + t * (b.2 - a.2),
            );
            push(d as f32 <= canvas.depth(x, y) + tol, (x, y));
        }
    }
    if let Some(&l) = pts.last() {
        push(l.2 as f32 <= canvas.depth(l.0, l.1) + tol, (l.0, l.1));
    }
    runs
}

/// Chooses the camera bearing (and, when the routes stay hidden, a steeper elevation) that
/// hides the least of the routes (see the module docs). Returns `(azimuth, elevation)`.
#[allow(clippy::too_many_arguments)]
fn choose_camera(
    scene: &Scene<'_>,
    cells: (usize, usize, usize, usize),
    el: f64,
    fixed_az: Option<f64>,
    world: &(dyn Fn(f64, f64, f64) -> V3 + Sync),
    target: V3,
    dist: f64,
    base_z: f64,
) -> (f64, f64) {
    let pts = route_points(scene, 150);
    let mesh = Mesh::build(scene.terrain, cells, 120, world);
    let colors = vec![[0, 0, 0]; mesh.pos.len()];
    let (dx, dy) = (scene.goal.0 - scene.start.0, scene.goal.1 - scene.start.1);
    let bearing = dx.atan2(dy);
    let mut best = (f64::MAX, fixed_az.unwrap_or(202.5), el);
    let mut best_hidden = 1.0;
    let azimuths: Vec<f64> = match fixed_az {
        Some(a) => vec![a],
        None => (0..12)
            .map(|k| (202.5 + 30.0 * f64::from(k)).rem_euclid(360.0))
            .collect(),
    };
    let mut elevations = vec![el];
    for e in [50.0, 65.0] {
        if e > el + 1.0 {
            elevations.push(e);
        }
    }
    let tol = (dist * 0.004) as f32;
    // The hidden fraction of the routes seen from one candidate camera.
    let hidden_from = |az: f64, e: f64| -> f64 {
        let mut cam = Camera::looking(az, e, target, dist);
        cam.fit(mesh.pos.iter().copied(), (0.0, 0.0, 360.0, 240.0));
        let mut canvas = Canvas::new(360, 240, [0, 0, 0]);
        mesh.draw(&cam, &mut canvas, &colors, base_z, [0.0, 0.0, 1.0]);
        if pts.is_empty() {
            0.0
        } else {
            pts.iter()
                .filter(|p| {
                    let (x, y, d) = cam.project(world(p.0, p.1, p.2));
                    d as f32 > canvas.depth(x, y) + tol
                })
                .count() as f64
                / pts.len() as f64
        }
    };
    for (ei, &e) in elevations.iter().enumerate() {
        // Candidates are rendered in parallel and scored in their fixed order, so the choice
        // does not depend on the thread count.
        let hidden: Vec<f64> = azimuths.par_iter().map(|&az| hidden_from(az, e)).collect();
        for (&az, &hidden) in azimuths.iter().zip(&hidden) {
            let across = (az.to_radians() - bearing).cos().abs();
            let pref = (1.0 - (az - 202.5).to_radians().cos()) / 2.0;
            let steeper = 0.06 * ei as f64;
            let score = hidden + 0.2 * across + 0.08 * pref + steeper;
            if score < best.0 {
                best = (score, az, e);
                best_hidden = hidden;
            }
        }
        // A view that hides at most 5 % needs no steeper camera.
        if best_hidden <= 0.05 {
            break;
        }
    }
    (best.1, best.2)
}

/// Draws the 3D view of `scene`.
pub fn view3d_figure(scene: &Scene<'_>, style: &View3dStyle) -> Result<Figure, RenderError> {
    style.validate()?;
    super::style::check_scene(scene)?;
    let theme = &style.theme;
    let terrain = scene.terrain;
    let win = scene.window();
    let cells = window_cells(terrain, win);
    let (lo_ws, hi_ws) = terrain.elevation_range();
    // Relief of the window.
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for r in cells.1..cells.3 {
        for c in cells.0..cells.2 {
            let z = f64::from(*terrain.elevation().at(c, r));
            if z.is_finite() {
                lo = lo.min(z);
                hi = hi.max(z);
            }
        }
    }
    if lo > hi {
        (lo, hi) = (lo_ws, hi_ws);
    }
    let relief = (hi - lo).max(1.0);
    let (ew, eh) = (win.2 - win.0, win.3 - win.1);
    let exag = style
        .vertical_exaggeration
        .unwrap_or_else(|| auto_exaggeration(hi - lo, ew.max(eh)));
    let (cxm, cym) = ((win.0 + win.2) / 2.0, (win.1 + win.3) / 2.0);
    let world = move |x: f64, y: f64, z: f64| -> V3 { [x - cxm, y - cym, (z - lo) * exag] };
    let base_z = -0.12 * relief * exag;
    let diag = ew.hypot(eh);
    let target = [0.0, 0.0, 0.35 * relief * exag];
    let dist = 1.8 * diag;
    let (az, el) = if style.auto_camera {
        choose_camera(
            scene,
            cells,
            style.view_elevation_deg,
            style.view_azimuth_deg,
            &world,
            target,
            dist,
            base_z,
        )
    } else {
        (
            style.view_azimuth_deg.unwrap_or(202.5),
            style.view_elevation_deg,
        )
    };
    let mesh = Mesh::build(terrain, cells, style.max_quads, &world);
    let mut cam = Camera::looking(az, el, target, dist);

    // Layout: title, viewport on the left, colour bar and legend on the right.
    let show_valleys = style.show_valleys && scene.valleys.is_some();
    let rw = theme.route_width_px as f32;
    let mut items = furniture::route_items(scene.routes, theme);
    if !scene.routes.is_empty() {
        items.push(LegendItem::line(
            "Ground shadow",
            Color::rgba([20, 20, 20], 0.5),
            rw,
            None,
        ));
        if style.drop_lines > 0 {
            items.push(LegendItem::line(
                "Height above ground",
                scale(theme.muted_text, 0.8),
                1.0,
                None,
            ));
        }
        items.push(LegendItem::line(
            "Hidden by terrain",
            Color::rgba(theme.muted_text, 0.8),
            2.0,
            Some((6.0, 4.0)),
        ));
    }
    items.extend(furniture::endpoint_items(theme));
    if show_valleys {
        items.push(LegendItem::patch(
            "Valley cells",
            Color::rgba(theme.valley, 0.5),
            None,
        ));
    }
    let (leg_w, leg_h) = furniture::legend_size(&items, None, theme);
    let cb_w = furniture::colorbar_width(lo_ws, hi_ws, 16.0, "Elevation (m)", theme);
    let panel_w = f64::from(leg_w.max(cb_w));
    let m = f64::from(theme.margin_px as u32);
    let (w, h) = (style.width_px, style.height_px);
    let title = style
        .title
        .clone()
        .unwrap_or_else(|| format!("3D view of {}", terrain.name));
    let subtitle = style.subtitle.clone().unwrap_or_else(|| {
        format!(
            "Seen from the {} at {:.0}° elevation; vertical exaggeration ×{:.1}; {:.1} × {:.1} km",
            compass_name(az),
            el,
            exag,
            ew / 1000.0,
            eh / 1000.0
        )
    });
    let mut fig = Figure::new(w as u32, h as u32, theme.background);
    let header = f64::from(furniture::title_block(
        &mut fig,
        &title,
        Some(&subtitle),
        w as f32,
        theme,
    ));
    let vp = (
        m,
        header,
        (w as f64 - 2.0 * m - 24.0 - panel_w).max(32.0),
        (h as f64 - header - m).max(32.0),
    );
    let route_world: Vec<V3> = route_points(scene, 400)
        .into_iter()
        .map(|p| world(p.0, p.1, p.2))
        .collect();
    let corners = [
        (win.0, win.1),
        (win.2, win.1),
        (win.0, win.3),
        (win.2, win.3),
    ]
    .map(|(x, y)| [x - cxm, y - cym, base_z]);
    cam.fit(
        mesh.pos.iter().copied().chain(corners).chain(route_world),
        vp,
    );

    // Terrain raster.
    let mut canvas = Canvas::new(w, h, theme.background);
    for y in vp.1 as usize..((vp.1 + vp.3) as usize).min(h) {
        let t = (y as f64 - vp.1) / vp.3;
        let c = mix([214, 228, 242], theme.background, t.clamp(0.0, 1.0));
        for x in vp.0 as usize..((vp.0 + vp.2) as usize).min(w) {
            canvas.color[y * w + x] = c;
        }
    }
    let (sa, se) = (
        theme.sun_azimuth_deg.to_radians(),
        theme.sun_altitude_deg.to_radians(),
    );
    let sun = [se.cos() * sa.sin(), se.cos() * sa.cos(), se.sin()];
    let flat = se.sin();
    let lut = theme.ramp.table(1024);
    let (nc, nr) = (mesh.nc(), mesh.nr());
    let (gw, gh) = (terrain.width(), terrain.height());
    let valley_at = |i: usize, j: usize| -> bool {
        let Some(v) = scene.valleys.filter(|_| show_valleys) else {
            return false;
        };
        let (c, r) = (mesh.cols[i], mesh.rows[j]);
        let half = mesh.step / 2;
        (r.saturating_sub(half)..(r + half + 1).min(gh)).any(|rr| {
            (c.saturating_sub(half)..(c + half + 1).min(gw)).any(|cc| *v.mask().at(cc, rr))
        })
    };
    let mut colors = vec![theme.no_fly; nc * nr];
    for j in 0..nr {
        for i in 0..nc {
            let q = j * nc + i;
            if mesh.void[q] {
                continue;
            }
            let p = mesh.pos[q];
            let at = |ii: usize, jj: usize| mesh.pos[jj * nc + ii];
            let (il, ir) = (i.saturating_sub(1), (i + 1).min(nc - 1));
            let (jn, js) = (j.saturating_sub(1), (j + 1).min(nr - 1));
            let n = norm(cross(sub(at(ir, j), at(il, j)), sub(at(i, jn), at(i, js))));
            let lit = dot(n, sun).max(0.0);
            let z = p[2] / exag + lo;
            let t = ((z - lo_ws) / (hi_ws - lo_ws).max(1e-9)).clamp(0.0, 1.0);
            let mut c = shade(
                lut[(t * 1023.0 + 0.5) as usize],
                lit,
                flat,
                theme.relief_strength,
            );
            if valley_at(i, j) {
                c = mix(c, theme.valley, 0.3);
            }
            colors[q] = c;
        }
    }
    mesh.draw(&cam, &mut canvas, &colors, base_z, sun);
    let tol = (dist * 0.004) as f32;

    // Vector layers over the raster: hidden parts, shadows, drop lines, visible routes.
    let mut vectors = Figure::new(1, 1, theme.background);
    let mut on_top = Figure::new(1, 1, theme.background);
    let hidden_stroke = |c: Rgb| Stroke::new(Color::rgba(c, 0.6), 2.0).dashed(6.0, 4.0);
    for (ri, (_, route)) in scene.routes.iter().enumerate().rev() {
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
        for (vis, line) in visibility_runs(&ground, &canvas, tol) {
            if vis {
                vectors.line(line, Stroke::new(Color::rgba([20, 20, 20], 0.5), rw));
            }
        }
        if style.drop_lines > 0 {
            let len = route.samples.last().map_or(0.0, |s| s.s);
            let spacing = (len / style.drop_lines as f64).max(1e-9);
            let mut next = 0.0;
            for (i, s) in route.samples.iter().enumerate() {
                if s.s + 1e-9 < next {
                    continue;
                }
                next = s.s + spacing;
                for (vis, line) in visibility_runs(&[air[i], ground[i]], &canvas, tol) {
                    if vis {
                        vectors.line(line, Stroke::new(Color::rgba(scale(color, 0.6), 0.8), 1.0));
                    }
                }
            }
        }
        for (vis, line) in visibility_runs(&air, &canvas, tol) {
            if vis {
                on_top.line(
                    line.clone(),
                    Stroke::new(Color::rgba(theme.route_halo, 0.9), rw + 3.0),
                );
                on_top.line(line, Stroke::new(color, rw));
            } else {
                vectors.line(line, hidden_stroke(color));
            }
        }
    }
    fig.push(Element::Raster {
        x: 0.0,
        y: 0.0,
        scale: 1.0,
        image: Arc::new(Raster {
            width: w,
            height: h,
            pixels: canvas.color,
        }),
    });
    // The title was drawn before the raster: move its text to the end.
    let mut titles: Vec<Element> = fig.elements.drain(..fig.elements.len() - 1).collect();
    fig.elements.append(&mut vectors.elements);
    fig.elements.append(&mut on_top.elements);
    fig.elements.append(&mut titles);

    // Start and goal on the ground, with a pin up to the first route's first/last point.
    for (p, shape, fill, end) in [
        (scene.start, MarkerShape::Circle, theme.start, false),
        (scene.goal, MarkerShape::Star, theme.goal, true),
    ] {
        let gz = terrain.elevation_at(p.0, p.1).unwrap_or(lo);
        let (gx, gy, _) = cam.project(world(p.0, p.1, gz));
        let top_z = scene
            .routes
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
        fig.line(
            vec![(gx as f32, gy as f32), (tx as f32, ty as f32)],
            Stroke::new(theme.text, 1.5),
        );
        let r = if shape == MarkerShape::Star { 8.5 } else { 7.0 };
        furniture::marker(&mut fig, shape, tx as f32, ty as f32, r, fill, theme.text);
    }
    for (i, v) in scene.overlays.via_points.iter().enumerate() {
        let gz = terrain.elevation_at(v.0, v.1).unwrap_or(lo);
        let (x, y, _) = cam.project(world(v.0, v.1, gz));
        furniture::marker(
            &mut fig,
            MarkerShape::Diamond,
            x as f32,
            y as f32,
            6.0,
            theme.via,
            theme.text,
        );
        fig.text(
            Text::new(
                format!("{}", i + 1),
                x as f32 + 8.0,
                y as f32 - 6.0,
                theme.tick_size as f32,
                theme.text,
            )
            .bold()
            .halo(theme.background, 2.0)
            .anchored(Anchor::Start, VAlign::Middle),
        );
    }
    for t in &scene.overlays.threats {
        let gz = terrain.elevation_at(t.x, t.y).unwrap_or(lo);
        let (x, y, _) = cam.project(world(t.x, t.y, gz));
        furniture::marker(
            &mut fig,
            MarkerShape::Triangle,
            x as f32,
            y as f32,
            6.0,
            theme.threat,
            theme.text,
        );
    }
    fig.text(
        Text::new(
            format!("Vertical exaggeration ×{exag:.1}"),
            (vp.0 + 8.0) as f32,
            (vp.1 + vp.3 - 6.0) as f32,
            theme.tick_size as f32,
            theme.text,
        )
        .anchored(Anchor::Start, VAlign::Bottom)
        .halo(theme.background, 2.0),
    );

    // Colour bar and legend.
    let px = (vp.0 + vp.2 + 24.0) as f32;
    let bar_h = (vp.3 * 0.35).clamp(90.0, 260.0) as f32;
    let ramp = |t: f64| theme.ramp.at(t);
    furniture::colorbar(
        &mut fig,
        px,
        vp.1 as f32,
        16.0,
        bar_h,
        lo_ws,
        hi_ws,
        "Elevation (m)",
        ramp,
        theme,
    );
    let cb_h = furniture::colorbar_heading_height(theme) + bar_h;
    let ly = if vp.1 as f32 + cb_h + 24.0 + leg_h <= h as f32 {
        vp.1 as f32 + cb_h + 24.0
    } else {
        vp.1 as f32
    };
    furniture::legend(&mut fig, px, ly, &items, None, theme);
    Ok(fig)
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
        let mut c = Canvas::new(20, 20, [0, 0, 0]);
        c.triangle(
            [(0.0, 0.0, 1.0), (20.0, 0.0, 1.0), (0.0, 20.0, 1.0)],
            [[255, 0, 0]; 3],
        );
        c.triangle(
            [(0.0, 0.0, 2.0), (20.0, 0.0, 2.0), (0.0, 20.0, 2.0)],
            [[0, 255, 0]; 3],
        );
        assert_eq!(c.color[3 * 20 + 3], [255, 0, 0]);
        assert_eq!(c.color[18 * 20 + 18], [0, 0, 0]);
    }

    #[test]
    fn exaggeration_follows_relief() {
        assert!(auto_exaggeration(100.0, 10_000.0) > auto_exaggeration(2000.0, 10_000.0));
        assert!(auto_exaggeration(5000.0, 10_000.0) >= 1.0);
        assert_eq!(auto_exaggeration(0.5, 10_000.0), 1.0);
    }

    #[test]
    fn runs_split_where_the_depth_test_fails() {
        let mut c = Canvas::new(40, 10, [0, 0, 0]);
        for x in 20..40 {
            for y in 0..10 {
                c.z[y * 40 + x] = 1.0;
            }
        }
        let runs = visibility_runs(&[(0.0, 5.0, 5.0), (39.0, 5.0, 5.0)], &c, 0.1);
        assert_eq!(runs.len(), 2);
        assert!(runs[0].0 && !runs[1].0);
    }
}
