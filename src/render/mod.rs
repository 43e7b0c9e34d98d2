//! Pictures: 2D map, 3D perspective view and elevation profile (PNG).
//!
//! [`Image`] is the RGB canvas every picture is drawn on.

pub mod image;

pub use image::{Image, Rgb};
