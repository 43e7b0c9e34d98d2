//! Pictures: the 2D route map, the 3D perspective view and the elevation profile (PNG).
//!
//! Every picture is drawn on an [`Image`] in the same look, set by one [`Theme`] (fonts,
//! palette, margins, line widths, sun) carried inside each picture's style struct:
//!
//! | picture | function | style |
//! |---|---|---|
//! | 2D map: relief, valley points, routes, start/goal, legend, colour bar, scale bar | [`render_map`] | [`MapStyle`] |
//! | 3D perspective view with routes and altitude drop lines | [`render_view3d`] | [`View3dStyle`] |
//! | elevation profile: terrain, clearance band, flight altitude | [`render_profile`] | [`ProfileStyle`] |
//!
//! [`save_set`] writes all three for one [`Scene`].
//!
//! Building blocks: [`text`] (bitmap font), [`draw`] (antialiased primitives), [`colormap`]
//! (elevation ramp, planner palette), [`legend`] (titles, legends, bars, ticks).

pub mod colormap;
pub mod draw;
pub mod image;
pub mod legend;
pub mod map2d;
pub mod profile;
pub mod set;
pub mod style;
pub mod text;
pub mod view3d;

pub use colormap::{ColorRamp, PLANNER_PALETTE};
pub use image::{Image, Rgb};
pub use map2d::{MapFrame, MapStyle, map_frame, render_map};
pub use profile::{ProfileStyle, render_profile};
pub use set::{Scene, save_set};
pub use style::{RenderError, Theme};
pub use view3d::{View3dStyle, render_view3d};
