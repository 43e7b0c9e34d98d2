//! The scene every picture is built as: a [`Figure`] is a list of [`Element`]s (rasters, paths,
//! circles, text, clipped groups) in pixel coordinates, y down. Two backends draw it:
//! [`Figure::to_pixmap`] / [`Figure::save_png`] (tiny-skia, anti-aliased, TrueType text from
//! the embedded font) and [`Figure::to_svg`] / [`Figure::save_svg`] (vector, text as `<text>`).
//!
//! Both backends place text the same way: [`super::font::layout`] gives the baseline from the
//! font's metrics, so the SVG's `<text x y>` is the PNG's glyph origin.

use std::path::Path;
use std::sync::Arc;

use super::font::{self, FontWeight};
use super::image::Rgb;
use super::style::RenderError;

/// A colour with opacity in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Color {
    /// sRGB.
    pub rgb: Rgb,
    /// Opacity.
    pub alpha: f32,
}

impl Color {
    /// An opaque colour.
    pub const fn rgb(rgb: Rgb) -> Self {
        Self { rgb, alpha: 1.0 }
    }
    /// `rgb` at opacity `alpha`.
    pub const fn rgba(rgb: Rgb, alpha: f32) -> Self {
        Self { rgb, alpha }
    }
}

impl From<Rgb> for Color {
    fn from(rgb: Rgb) -> Self {
        Self::rgb(rgb)
    }
}

/// How a path's outline is drawn (round caps and joins).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    /// Colour.
    pub color: Color,
    /// Width in pixels.
    pub width: f32,
    /// Dash pattern `(on, off)` in pixels.
    pub dash: Option<(f32, f32)>,
}

impl Stroke {
    /// A solid stroke.
    pub fn new(color: impl Into<Color>, width: f32) -> Self {
        Self {
            color: color.into(),
            width,
            dash: None,
        }
    }
    /// The same stroke, dashed.
    pub fn dashed(mut self, on: f32, off: f32) -> Self {
        self.dash = Some((on, off));
        self
    }
}

/// Horizontal text anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// `x` is the left end.
    Start,
    /// `x` is the middle.
    Middle,
    /// `x` is the right end.
    End,
}

/// Vertical placement of text relative to `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VAlign {
    /// `y` is the top of the line (ascender).
    Top,
    /// `y` is the middle of the line.
    Middle,
    /// `y` is the baseline.
    Baseline,
    /// `y` is the bottom of the line (descender).
    Bottom,
}

/// A line of text.
#[derive(Debug, Clone, PartialEq)]
pub struct Text {
    /// The text (one line).
    pub text: String,
    /// Anchor point x (pixels).
    pub x: f32,
    /// Anchor point y (pixels).
    pub y: f32,
    /// Font size (em, pixels).
    pub size: f32,
    /// Colour.
    pub color: Rgb,
    /// Weight.
    pub weight: FontWeight,
    /// Horizontal anchor.
    pub anchor: Anchor,
    /// Vertical placement.
    pub valign: VAlign,
    /// Rotated 90° counter-clockwise (reads bottom to top) about the anchor point.
    pub vertical: bool,
    /// Outline of this colour and radius (pixels) under the glyphs, for contrast on pictures.
    pub halo: Option<(Rgb, f32)>,
}

impl Text {
    /// Regular text at `(x, y)`, anchored at its start and top.
    pub fn new(text: impl Into<String>, x: f32, y: f32, size: f32, color: Rgb) -> Self {
        Self {
            text: text.into(),
            x,
            y,
            size,
            color,
            weight: FontWeight::Regular,
            anchor: Anchor::Start,
            valign: VAlign::Top,
            vertical: false,
            halo: None,
        }
    }
    /// With anchors.
    pub fn anchored(mut self, anchor: Anchor, valign: VAlign) -> Self {
        self.anchor = anchor;
        self.valign = valign;
        self
    }
    /// Bold.
    pub fn bold(mut self) -> Self {
        self.weight = FontWeight::Bold;
        self
    }
    /// With a halo.
    pub fn halo(mut self, color: Rgb, radius: f32) -> Self {
        self.halo = Some((color, radius));
        self
    }
    /// Rotated to read bottom to top.
    pub fn vertical(mut self) -> Self {
        self.vertical = true;
        self
    }
    /// The baseline origin `(x, y)` of the unrotated line and its advance width.
    pub fn origin(&self) -> (f32, f32, f32) {
        let m = font::metrics(self.size, self.weight);
        let w = font::text_width(&self.text, self.size, self.weight);
        let dx = match self.anchor {
            Anchor::Start => 0.0,
            Anchor::Middle => -w / 2.0,
            Anchor::End => -w,
        };
        let dy = match self.valign {
            VAlign::Top => m.ascent,
            VAlign::Middle => m.ascent - (m.ascent - m.descent) / 2.0,
            VAlign::Baseline => 0.0,
            VAlign::Bottom => m.descent,
        };
        (dx, dy, w)
    }
    /// The box `(x0, y0, x1, y1)` the line covers (ascent to descent, advance width), after
    /// rotation.
    pub fn extent(&self) -> (f32, f32, f32, f32) {
        let m = font::metrics(self.size, self.weight);
        let (dx, dy, w) = self.origin();
        // Unrotated box relative to the anchor: u in [dx, dx + w], v in [dy - ascent, dy - descent].
        let (u0, u1, v0, v1) = (dx, dx + w, dy - m.ascent, dy - m.descent);
        if self.vertical {
            // (u, v) -> (x + v, y - u)
            (self.x + v0, self.y - u1, self.x + v1, self.y - u0)
        } else {
            (self.x + u0, self.y + v0, self.x + u1, self.y + v1)
        }
    }
}

/// A raster image placed in the figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major pixels, row 0 at the top.
    pub pixels: Vec<Rgb>,
}

/// One drawing element.
#[derive(Debug, Clone, PartialEq)]
pub enum Element {
    /// A raster with its top-left corner at `(x, y)`, drawn at `scale` figure pixels per raster
    /// pixel.
    Raster {
        /// Left.
        x: f32,
        /// Top.
        y: f32,
        /// Figure pixels per raster pixel.
        scale: f32,
        /// The image.
        image: Arc<Raster>,
    },
    /// A polyline or polygon.
    Path {
        /// Vertices.
        points: Vec<(f32, f32)>,
        /// Closed (a polygon).
        closed: bool,
        /// Fill (for closed paths).
        fill: Option<Color>,
        /// Outline.
        stroke: Option<Stroke>,
    },
    /// A circle.
    Circle {
        /// Centre x.
        cx: f32,
        /// Centre y.
        cy: f32,
        /// Radius.
        r: f32,
        /// Fill.
        fill: Option<Color>,
        /// Outline.
        stroke: Option<Stroke>,
    },
    /// Text.
    Text(Text),
    /// Children clipped to the rectangle `(x, y, w, h)`.
    Clip {
        /// The clip rectangle.
        rect: (f32, f32, f32, f32),
        /// What is clipped.
        children: Vec<Element>,
    },
}

/// A picture as a list of elements, drawn in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Page colour.
    pub background: Rgb,
    /// Elements, back to front.
    pub elements: Vec<Element>,
}

/// Largest figure side in pixels.
pub const MAX_SIDE: u32 = 8192;

impl Figure {
    /// An empty figure; sides are clamped to `[1, MAX_SIDE]`.
    pub fn new(width: u32, height: u32, background: Rgb) -> Self {
        Self {
            width: width.clamp(1, MAX_SIDE),
            height: height.clamp(1, MAX_SIDE),
            background,
            elements: Vec::new(),
        }
    }

    /// Appends an element.
    pub fn push(&mut self, e: Element) {
        self.elements.push(e);
    }

    /// A polyline.
    pub fn line(&mut self, points: Vec<(f32, f32)>, stroke: Stroke) {
        if points.len() >= 2 {
            self.push(Element::Path {
                points,
                closed: false,
                fill: None,
                stroke: Some(stroke),
            });
        }
    }

    /// A polygon.
    pub fn polygon(
        &mut self,
        points: Vec<(f32, f32)>,
        fill: Option<Color>,
        stroke: Option<Stroke>,
    ) {
        if points.len() >= 3 {
            self.push(Element::Path {
                points,
                closed: true,
                fill,
                stroke,
            });
        }
    }

    /// An axis-aligned rectangle.
    pub fn rect(
        &mut self,
        x: f32,
        y: f32,
        w: f32,
        h: f32,
        fill: Option<Color>,
        stroke: Option<Stroke>,
    ) {
        self.polygon(
            vec![(x, y), (x + w, y), (x + w, y + h), (x, y + h)],
            fill,
            stroke,
        );
    }

    /// A circle.
    pub fn circle(
        &mut self,
        cx: f32,
        cy: f32,
        r: f32,
        fill: Option<Color>,
        stroke: Option<Stroke>,
    ) {
        self.push(Element::Circle {
            cx,
            cy,
            r,
            fill,
            stroke,
        });
    }

    /// Text.
    pub fn text(&mut self, t: Text) {
        if !t.text.is_empty() {
            self.push(Element::Text(t));
        }
    }

    /// Every text element (also inside clips), in drawing order.
    pub fn texts(&self) -> Vec<&Text> {
        fn walk<'a>(es: &'a [Element], out: &mut Vec<&'a Text>) {
            for e in es {
                match e {
                    Element::Text(t) => out.push(t),
                    Element::Clip { children, .. } => walk(children, out),
                    _ => {}
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.elements, &mut out);
        out
    }

    /// Draws the figure with tiny-skia.
    pub fn to_pixmap(&self) -> tiny_skia::Pixmap {
        super::png::draw(self)
    }

    /// The figure as an RGB image.
    pub fn to_image(&self) -> super::Image {
        let pm = self.to_pixmap();
        let pixels = pm
            .pixels()
            .iter()
            .map(|p| {
                let c = p.demultiply();
                [c.red(), c.green(), c.blue()]
            })
            .collect();
        super::Image::from_pixels(pm.width() as usize, pm.height() as usize, pixels)
            .expect("the pixmap's pixel count")
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> String {
        super::svg::write(self)
    }

    /// Writes the PNG atomically.
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        let img = self.to_image();
        let bytes = img.encode_png().map_err(|e| RenderError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        write_atomic(path, &bytes)
    }

    /// Writes the SVG atomically.
    pub fn save_svg(&self, path: &Path) -> Result<(), RenderError> {
        write_atomic(path, self.to_svg().as_bytes())
    }
}

/// Writes `bytes` to a temporary file in `path`'s folder, syncs it and renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RenderError> {
    use std::io::Write;
    let io = |e: std::io::Error| RenderError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "picture".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.flush()?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_extent_follows_anchor_and_rotation() {
        let t = Text::new("Hello", 100.0, 50.0, 20.0, [0, 0, 0]);
        let (x0, y0, x1, y1) = t.extent();
        assert_eq!((x0, y0), (100.0, 50.0));
        assert!(x1 > 140.0 && y1 > 70.0, "{x1} {y1}");
        let c = t.clone().anchored(Anchor::Middle, VAlign::Middle);
        let (a, b, cx, d) = c.extent();
        assert!(((a + cx) / 2.0 - 100.0).abs() < 0.01 && ((b + d) / 2.0 - 50.0).abs() < 0.01);
        let v = t.vertical().anchored(Anchor::Middle, VAlign::Top);
        let (a, b, cx, d) = v.extent();
        assert!(cx - a < d - b, "vertical text is taller than wide");
        assert!(((b + d) / 2.0 - 50.0).abs() < 0.01);
    }

    #[test]
    fn atomic_write_replaces_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.svg");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(write_atomic(&dir.path().join("no/such/dir/x.png"), b"x").is_err());
    }
}
