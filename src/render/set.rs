//! The standard picture set of a run — map, 3D view and profile in one look — written next to
//! each other as `<prefix>-map`, `<prefix>-3d`, `<prefix>-profile` in each requested format
//! (`.png`, `.svg`), each file atomically.

use std::path::{Path, PathBuf};

use super::figure::Figure;
use super::{
    MapStyle, ProfileStyle, RenderError, Scene, View3dStyle, map_figure, profile_figure,
    view3d_figure,
};

/// Which files [`save_set`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Formats {
    /// Write `.png` files.
    pub png: bool,
    /// Write `.svg` files.
    pub svg: bool,
}

impl Formats {
    /// PNG only.
    pub const PNG: Self = Self {
        png: true,
        svg: false,
    };
    /// SVG only.
    pub const SVG: Self = Self {
        png: false,
        svg: true,
    };
    /// Both.
    pub const BOTH: Self = Self {
        png: true,
        svg: true,
    };
}

/// The pictures of `scene`: `("map", map)`, `("3d", view)` and, when there are routes,
/// `("profile", profile)`.
pub fn figures(scene: &Scene<'_>) -> Result<Vec<(&'static str, Figure)>, RenderError> {
    let map = map_figure(
        scene,
        &MapStyle {
            title: Some(scene.title.to_string()),
            ..MapStyle::default()
        },
    )?;
    let view = view3d_figure(
        scene,
        &View3dStyle {
            title: Some(format!("{} — 3D view", scene.title)),
            ..View3dStyle::default()
        },
    )?;
    let mut out = vec![("map", map), ("3d", view)];
    if !scene.routes.is_empty() {
        out.push((
            "profile",
            profile_figure(
                scene.routes,
                &ProfileStyle {
                    title: Some(format!("{} — elevation profile", scene.title)),
                    safety_margin_m: scene.safety_margin_m,
                    elevation_range: Some(scene.terrain.elevation_range()),
                    bands: scene.overlays.profile_bands.clone(),
                    ..ProfileStyle::default()
                },
            )?,
        ));
    }
    Ok(out)
}

/// Renders the pictures of `scene` and writes them in `formats`; returns the paths written.
pub fn save_set(
    prefix: &Path,
    scene: &Scene<'_>,
    formats: Formats,
) -> Result<Vec<PathBuf>, RenderError> {
    let mut written = Vec::new();
    for (name, fig) in figures(scene)? {
        if formats.png {
            let p = with_suffix(prefix, name, "png");
            fig.save_png(&p)?;
            written.push(p);
        }
        if formats.svg {
            let p = with_suffix(prefix, name, "svg");
            fig.save_svg(&p)?;
            written.push(p);
        }
    }
    Ok(written)
}

/// `dir/name` + `-suffix.ext`.
pub fn with_suffix(prefix: &Path, suffix: &str, ext: &str) -> PathBuf {
    let name = prefix
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = if name.is_empty() {
        "route".to_string()
    } else {
        name
    };
    prefix.with_file_name(format!("{name}-{suffix}.{ext}"))
}
