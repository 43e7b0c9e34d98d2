//! Picture options shared by `plan`, `compare` and `valleys`: the framing flag and writing a
//! scene's picture set as PNG and/or SVG.

use std::path::{Path, PathBuf};

use anyhow::Context;
use thalweg::render::{Framing, Scene, figures, set::with_suffix};

/// `--frame`: what the map and the 3D view show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FrameArg {
    /// The routes with context around them.
    Route,
    /// The whole workspace.
    Workspace,
}

impl FrameArg {
    /// The library's framing.
    pub fn framing(self) -> Framing {
        match self {
            FrameArg::Route => Framing::Route,
            FrameArg::Workspace => Framing::Workspace,
        }
    }
}

/// Writes `<png>-{map,3d,profile}.png` and `<svg>-{map,3d,profile}.svg` for the prefixes
/// given (each picture is built once); returns the files written.
pub fn write_pictures(
    scene: &Scene<'_>,
    png: Option<&Path>,
    svg: Option<&Path>,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if png.is_none() && svg.is_none() {
        return Ok(written);
    }
    for (name, fig) in figures(scene).context("drawing the pictures")? {
        if let Some(p) = png {
            let path = with_suffix(p, name, "png");
            fig.save_png(&path)?;
            written.push(path);
        }
        if let Some(s) = svg {
            let path = with_suffix(s, name, "svg");
            fig.save_svg(&path)?;
            written.push(path);
        }
    }
    Ok(written)
}
