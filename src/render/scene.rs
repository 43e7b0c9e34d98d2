//! What a picture set shows: [`Scene`] (workspace, valleys, routes, start and goal, the
//! clearance margin, a title), [`Overlays`] for what a mission adds (via-points, no-fly zones,
//! threats, extra profile bands; empty by default) and the [`Framing`] of the map and 3D view.

use crate::plan::Route;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Which part of the workspace the map and the 3D view show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Framing {
    /// The routes, start, goal and overlays with context around them (default).
    #[default]
    Route,
    /// The whole workspace.
    Workspace,
}

/// A threat drawn on the map: position and optional danger radius.
#[derive(Debug, Clone, PartialEq)]
pub struct ThreatMark {
    /// Workspace metres east.
    pub x: f64,
    /// Workspace metres north.
    pub y: f64,
    /// Radius of its danger circle (m); `None` draws only the marker.
    pub radius_m: Option<f64>,
    /// Label next to the marker (may be empty).
    pub label: String,
}

/// Distance ranges along a route shaded on its profile (exposure, constraints).
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileBand {
    /// Legend label, e.g. "Exposed to threats".
    pub label: String,
    /// Colour.
    pub color: [u8; 3],
    /// Which route (index into [`Scene::routes`]) the ranges belong to; `None` for all.
    pub route: Option<usize>,
    /// `(from, to)` distances along the route (m).
    pub spans: Vec<(f64, f64)>,
}

/// Mission additions drawn when present; everything empty by default.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Overlays {
    /// Via-points in order (workspace metres).
    pub via_points: Vec<(f64, f64)>,
    /// No-fly zones as polygons (workspace metres, open or closed rings).
    pub no_fly_zones: Vec<Vec<(f64, f64)>>,
    /// Threats.
    pub threats: Vec<ThreatMark>,
    /// Extra bands on the profile.
    pub profile_bands: Vec<ProfileBand>,
}

impl Overlays {
    /// Every overlay point the framing should include (workspace metres).
    pub fn points(&self) -> Vec<(f64, f64)> {
        let mut v = self.via_points.clone();
        for z in &self.no_fly_zones {
            v.extend(z.iter().copied());
        }
        for t in &self.threats {
            let r = t.radius_m.unwrap_or(0.0);
            v.push((t.x - r, t.y - r));
            v.push((t.x + r, t.y + r));
        }
        v.retain(|p| p.0.is_finite() && p.1.is_finite());
        v
    }
}

/// What to draw: the workspace, its valleys, the routes (label, route), start and goal.
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    /// The workspace.
    pub terrain: &'a Terrain,
    /// Its valley map (drawn as thin translucent lines).
    pub valleys: Option<&'a ValleyMap>,
    /// Routes with their legend labels; the first is drawn on top.
    pub routes: &'a [(&'a str, &'a Route)],
    /// Start in workspace metres.
    pub start: (f64, f64),
    /// Goal in workspace metres.
    pub goal: (f64, f64),
    /// Safety margin drawn as the clearance band of the profile (m).
    pub safety_margin_m: f64,
    /// Title shared by the pictures.
    pub title: &'a str,
    /// Via-points, no-fly zones, threats, profile bands.
    pub overlays: Overlays,
    /// Map and 3D framing.
    pub framing: Framing,
}

impl<'a> Scene<'a> {
    /// A scene without overlays, framed on the routes, with a 50 m margin.
    pub fn new(
        terrain: &'a Terrain,
        routes: &'a [(&'a str, &'a Route)],
        start: (f64, f64),
        goal: (f64, f64),
        title: &'a str,
    ) -> Self {
        Self {
            terrain,
            valleys: None,
            routes,
            start,
            goal,
            safety_margin_m: 50.0,
            title,
            overlays: Overlays::default(),
            framing: Framing::Route,
        }
    }

    /// The workspace window `(x0, y0, x1, y1)` in metres the map and 3D view show: the whole
    /// workspace, or the box around routes, endpoints and overlays grown by 30 % of its larger
    /// side (at least 20 cells) on each side, widened towards a 4:3..3:4 shape, kept inside
    /// the workspace.
    pub fn window(&self) -> (f64, f64, f64, f64) {
        let (ew, eh) = self.terrain.extent();
        if self.framing == Framing::Workspace {
            return (0.0, 0.0, ew, eh);
        }
        let mut pts = vec![self.start, self.goal];
        for (_, r) in self.routes {
            pts.extend(r.samples.iter().map(|s| (s.x, s.y)));
        }
        pts.extend(self.overlays.points());
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (x, y) in pts
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
        {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            return (0.0, 0.0, ew, eh);
        }
        let pad = (0.3 * (x1 - x0).max(y1 - y0)).max(20.0 * self.terrain.cell_size());
        let (mut w, mut h) = (x1 - x0 + 2.0 * pad, y1 - y0 + 2.0 * pad);
        w = w.max(0.75 * h);
        h = h.max(0.75 * w);
        let fit = |c: f64, len: f64, ext: f64| -> (f64, f64) {
            let len = len.min(ext);
            let lo = (c - len / 2.0).clamp(0.0, ext - len);
            (lo, lo + len)
        };
        let (a, b) = fit((x0 + x1) / 2.0, w, ew);
        let (c, d) = fit((y0 + y1) / 2.0, h, eh);
        (a, c, b, d)
    }
}
