//! Pictures: the 2D route map, the 3D perspective view, the elevation profile and the valley
//! map, each built once as a [`Figure`] (a scene of rasters, paths and text) and drawn by two
//! backends: PNG through tiny-skia (anti-aliased, TrueType text from the embedded DejaVu Sans)
//! and SVG (vector, text as text).
//!
//! Every picture has the same look, set by one [`Theme`] carried inside each style struct:
//!
//! | picture | function | style |
//! |---|---|---|
//! | 2D map: relief, graticule, valley lines, overlays, routes, legend, colour bar, scale bar, north arrow | [`map_figure`] | [`MapStyle`] |
//! | 3D view: routes, ground shadows, drop lines, hidden parts dashed | [`view3d_figure`] | [`View3dStyle`] |
//! | elevation profile: terrain, clearance band, flight altitude, extra bands | [`profile_figure`] | [`ProfileStyle`] |
//! | valley map: relief with valley cells and a legend | [`valleys_figure`] | [`Theme`] |
//!
//! [`save_set`] writes map, 3D view and profile of one [`Scene`] as PNG and/or SVG.
//!
//! Building blocks: [`figure`] (the scene and atomic writing), [`png`] and [`svg`] (the
//! backends), [`font`] (measuring, rasterising and fitting text), [`furniture`] (titles,
//! legends, colour bars, scale bars, north arrow, ticks), [`colormap`] (elevation ramp,
//! planner palette).

pub mod colormap;
pub mod figure;
pub mod font;
pub mod furniture;
pub mod image;
pub mod map2d;
pub mod png;
pub mod profile;
pub mod scene;
pub mod set;
pub mod style;
pub mod svg;
pub mod valleys;
pub mod view3d;

pub use colormap::{ColorRamp, PLANNER_PALETTE};
pub use figure::Figure;
pub use image::{Image, Rgb};
pub use map2d::{MapFrame, MapStyle, map_figure};
pub use profile::{ProfileStyle, profile_figure};
pub use scene::{Framing, Overlays, ProfileBand, Scene, ThreatMark};
pub use set::{Formats, figures, save_set};
pub use style::{RenderError, Theme};
pub use valleys::valleys_figure;
pub use view3d::{View3dStyle, view3d_figure};
