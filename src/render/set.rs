//! The standard picture set of a planning run — map, 3D view and profile in one look — written
//! next to each other as `<prefix>-map.png`, `<prefix>-3d.png`, `<prefix>-profile.png`.

use std::path::{Path, PathBuf};

use super::{
    MapStyle, ProfileStyle, RenderError, View3dStyle, render_map, render_profile, render_view3d,
};
use crate::plan::Route;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// What to draw: the workspace, its valleys, the routes (label, route), start and goal.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// The workspace.
    pub terrain: &'a Terrain,
    /// Its valley map (valley points are drawn in red).
    pub valleys: Option<&'a ValleyMap>,
    /// Routes with their legend labels.
    pub routes: &'a [(&'a str, &'a Route)],
    /// Start in workspace metres.
    pub start: (f64, f64),
    /// Goal in workspace metres.
    pub goal: (f64, f64),
    /// Safety margin drawn as the clearance band of the profile (m).
    pub safety_margin_m: f64,
    /// Title shared by the three pictures.
    pub title: &'a str,
}

/// Renders the three pictures and writes them; returns the paths written.
pub fn save_set(prefix: &Path, scene: &Scene<'_>) -> Result<Vec<PathBuf>, RenderError> {
    let s = scene;
    let map = render_map(
        s.terrain,
        s.valleys,
        s.routes,
        s.start,
        s.goal,
        &MapStyle {
            title: Some(s.title.to_string()),
            ..MapStyle::default()
        },
    )?;
    let view = render_view3d(
        s.terrain,
        s.valleys,
        s.routes,
        s.start,
        s.goal,
        &View3dStyle {
            title: Some(s.title.to_string()),
            ..View3dStyle::default()
        },
    )?;
    let mut out = vec![with_suffix(prefix, "map"), with_suffix(prefix, "3d")];
    let mut images = vec![map, view];
    if !s.routes.is_empty() {
        images.push(render_profile(
            s.routes,
            &ProfileStyle {
                title: Some(format!("{} — elevation profile", s.title)),
                safety_margin_m: s.safety_margin_m,
                elevation_range: Some(s.terrain.elevation_range()),
                ..ProfileStyle::default()
            },
        )?);
        out.push(with_suffix(prefix, "profile"));
    }
    for (img, path) in images.iter().zip(&out) {
        img.save_png(path).map_err(|e| RenderError::Io {
            path: path.clone(),
            reason: e.to_string(),
        })?;
    }
    Ok(out)
}

/// `dir/name` + `-suffix.png`.
fn with_suffix(prefix: &Path, suffix: &str) -> PathBuf {
    let name = prefix
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = if name.is_empty() {
        "route".to_string()
    } else {
        name
    };
    prefix.with_file_name(format!("{name}-{suffix}.png"))
}
