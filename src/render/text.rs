//! Antialiased bitmap text for labels, titles and tick numbers.
//!
//! # Method
//! Glyphs come from the public-domain 8x8 font of the `font8x8` crate (IBM PC style, ASCII plus
//! Latin-1, so `°`, `×` and `±` are available). Text is set proportionally: each glyph advances by
//! the width of its inked columns plus one font pixel (a space is four font pixels). A string is
//! first rasterised into a coverage [`Mask`] at any (fractional) scale by 4x4 supersampling of the
//! bitmap, which gives smooth edges at non-integer scales, then composited onto the [`Image`]
//! with an anchor, an optional halo (a dilated mask in a contrasting colour, for labels drawn
//! over the map) and an optional 90° rotation (vertical axis titles).
//!
//! Units: pixels. One font pixel is `scale` image pixels; the line height is `8 * scale`.

use font8x8::legacy::{BASIC_LEGACY, LATIN_LEGACY};

use super::image::{Image, Rgb};

/// Supersampling factor per axis.
const SS: usize = 4;

/// The 8x8 bitmap of `c` (row bytes, bit 0 = leftmost pixel); `?` for unknown characters.
fn glyph(c: char) -> [u8; 8] {
    let code = c as u32;
    if code < 128 {
        BASIC_LEGACY[code as usize]
    } else if (0xA0..0x100).contains(&code) {
        LATIN_LEGACY[(code - 0xA0) as usize]
    } else if matches!(c, '\u{2010}'..='\u{2015}' | '\u{2212}') {
        // Hyphens, en and em dashes, minus sign.
        BASIC_LEGACY[b'-' as usize]
    } else if matches!(c, '\u{2018}' | '\u{2019}') {
        BASIC_LEGACY[b'\'' as usize]
    } else if matches!(c, '\u{201C}' | '\u{201D}') {
        BASIC_LEGACY[b'"' as usize]
    } else {
        BASIC_LEGACY[b'?' as usize]
    }
}

/// Inked column range `(first, last)` of a glyph, or `None` for blank glyphs.
fn ink_columns(g: &[u8; 8]) -> Option<(u32, u32)> {
    let all = g.iter().fold(0u8, |a, &b| a | b);
    if all == 0 {
        None
    } else {
        Some((all.trailing_zeros(), 7 - all.leading_zeros()))
    }
}

/// Glyph layout: for each character its bitmap, its first inked column and its x offset in
/// font pixels. Returns the layout and the total advance in font pixels.
fn layout(s: &str) -> (Vec<([u8; 8], u32, u32)>, u32) {
    let mut out = Vec::with_capacity(s.len());
    let mut x = 0u32;
    let mut first = true;
    for c in s.chars() {
        let g = glyph(c);
        match ink_columns(&g) {
            Some((a, b)) => {
                if !first {
                    x += 1;
                }
                out.push((g, a, x));
                x += b - a + 1;
            }
            None => x += if first { 4 } else { 3 },
        }
        first = false;
    }
    (out, x)
}

/// Width in image pixels of `s` set at `scale`.
pub fn text_width(s: &str, scale: f64) -> f64 {
    f64::from(layout(s).1) * scale
}

/// Height in image pixels of one line at `scale`.
pub fn text_height(scale: f64) -> f64 {
    8.0 * scale
}

/// A coverage raster in [0, 1], row-major.
#[derive(Debug, Clone)]
pub struct Mask {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Coverage per pixel.
    pub coverage: Vec<f32>,
}

impl Mask {
    /// The mask grown by `radius` pixels (max filter over a disc), for halos.
    pub fn dilated(&self, radius: usize) -> Mask {
        let r = radius as isize;
        let (w, h) = (self.width + 2 * radius, self.height + 2 * radius);
        let mut cov = vec![0f32; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut m = 0f32;
                for dy in -r..=r {
                    for dx in -r..=r {
                        if dx * dx + dy * dy > r * r + r {
                            continue;
                        }
                        let sx = x - r + dx;
                        let sy = y - r + dy;
                        if sx >= 0
                            && sy >= 0
                            && (sx as usize) < self.width
                            && (sy as usize) < self.height
                        {
                            m = m.max(self.coverage[sy as usize * self.width + sx as usize]);
                        }
                    }
                }
                cov[y as usize * w + x as usize] = m;
            }
        }
        Mask {
            width: w,
            height: h,
            coverage: cov,
        }
    }

    /// The mask rotated 90° counter-clockwise (text reading bottom to top).
    pub fn rotated_ccw(&self) -> Mask {
        let (w, h) = (self.height, self.width);
        let mut cov = vec![0f32; w * h];
        for y in 0..self.height {
            for x in 0..self.width {
                // (x, y) -> (y, W-1-x)
                let nx = y;
                let ny = self.width - 1 - x;
                cov[ny * w + nx] = self.coverage[y * self.width + x];
            }
        }
        Mask {
            width: w,
            height: h,
            coverage: cov,
        }
    }
}

/// Rasterises `s` at `scale` (image pixels per font pixel) into a coverage mask.
pub fn rasterize(s: &str, scale: f64) -> Mask {
    let scale = if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        1.0
    };
    let (glyphs, adv) = layout(s);
    let width = (f64::from(adv) * scale).ceil() as usize;
    let height = (8.0 * scale).ceil() as usize;
    let mut cov = vec![0f32; width * height];
    let inv = 1.0 / scale;
    let step = 1.0 / SS as f64;
    for (g, first_col, x0) in glyphs {
        let gx0 = (f64::from(x0) * scale).floor() as usize;
        let gw = (f64::from(8 - first_col) * scale).ceil() as usize + 1;
        for py in 0..height {
            for px in gx0..(gx0 + gw).min(width) {
                let mut hits = 0u32;
                for sy in 0..SS {
                    let fy = (py as f64 + (sy as f64 + 0.5) * step) * inv;
                    let row = fy as usize;
                    if row >= 8 {
                        continue;
                    }
                    let bits = g[row];
                    for sx in 0..SS {
                        let fx = (px as f64 + (sx as f64 + 0.5) * step) * inv - f64::from(x0);
                        if fx < 0.0 {
                            continue;
                        }
                        let col = fx as u32 + first_col;
                        if col < 8 && bits & (1 << col) != 0 {
                            hits += 1;
                        }
                    }
                }
                if hits > 0 {
                    let c = &mut cov[py * width + px];
                    *c = c.max(hits as f32 / (SS * SS) as f32);
                }
            }
        }
    }
    Mask {
        width,
        height,
        coverage: cov,
    }
}

/// Where the `(x, y)` given to [`draw_text`] sits on the text box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// Top-left corner.
    TopLeft,
    /// Middle of the top edge.
    TopCenter,
    /// Top-right corner.
    TopRight,
    /// Middle of the left edge.
    MiddleLeft,
    /// Centre.
    Center,
    /// Middle of the right edge.
    MiddleRight,
    /// Bottom-left corner.
    BottomLeft,
    /// Middle of the bottom edge.
    BottomCenter,
    /// Bottom-right corner.
    BottomRight,
}

impl Anchor {
    /// Fractions `(fx, fy)` of the box size to subtract from the anchor point.
    fn fractions(self) -> (f64, f64) {
        match self {
            Anchor::TopLeft => (0.0, 0.0),
            Anchor::TopCenter => (0.5, 0.0),
            Anchor::TopRight => (1.0, 0.0),
            Anchor::MiddleLeft => (0.0, 0.5),
            Anchor::Center => (0.5, 0.5),
            Anchor::MiddleRight => (1.0, 0.5),
            Anchor::BottomLeft => (0.0, 1.0),
            Anchor::BottomCenter => (0.5, 1.0),
            Anchor::BottomRight => (1.0, 1.0),
        }
    }
}

/// How to draw a piece of text.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextStyle {
    /// Image pixels per font pixel (2 gives 16 px lines).
    pub scale: f64,
    /// Text colour.
    pub color: Rgb,
    /// Optional halo `(colour, radius px)` drawn under the text.
    pub halo: Option<(Rgb, usize)>,
    /// Rotate 90° counter-clockwise (reads bottom to top).
    pub vertical: bool,
}

impl TextStyle {
    /// Plain horizontal text.
    pub fn new(scale: f64, color: Rgb) -> Self {
        Self {
            scale,
            color,
            halo: None,
            vertical: false,
        }
    }

    /// The same style with a halo.
    pub fn with_halo(mut self, color: Rgb, radius_px: usize) -> Self {
        self.halo = Some((color, radius_px));
        self
    }

    /// The same style rotated 90° counter-clockwise.
    pub fn rotated(mut self) -> Self {
        self.vertical = true;
        self
    }
}

fn composite(img: &mut Image, m: &Mask, x0: i64, y0: i64, color: Rgb) {
    for y in 0..m.height {
        for x in 0..m.width {
            let a = m.coverage[y * m.width + x];
            if a > 0.0 {
                img.blend(x0 + x as i64, y0 + y as i64, color, f64::from(a));
            }
        }
    }
}

/// Draws `s` with its `anchor` point at `(x, y)`; returns the drawn box `(x0, y0, w, h)`.
pub fn draw_text(
    img: &mut Image,
    x: f64,
    y: f64,
    s: &str,
    style: &TextStyle,
    anchor: Anchor,
) -> (i64, i64, usize, usize) {
    let mut m = rasterize(s, style.scale);
    if style.vertical {
        m = m.rotated_ccw();
    }
    let (fx, fy) = anchor.fractions();
    let x0 = (x - fx * m.width as f64).round() as i64;
    let y0 = (y - fy * m.height as f64).round() as i64;
    if let Some((hc, r)) = style.halo {
        let d = m.dilated(r);
        composite(img, &d, x0 - r as i64, y0 - r as i64, hc);
    }
    composite(img, &m, x0, y0, style.color);
    (x0, y0, m.width, m.height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn width_grows_with_text_and_scale() {
        assert!(text_width("1000 m", 2.0) > text_width("10 m", 2.0));
        assert!((text_width("A", 2.0) - 2.0 * text_width("A", 1.0)).abs() < 1e-9);
        // Proportional: "i" is narrower than "W".
        assert!(text_width("i", 1.0) < text_width("W", 1.0));
    }

    #[test]
    fn text_inks_pixels_inside_its_box() {
        let mut img = Image::new(200, 40, [255, 255, 255]);
        let (x0, y0, w, h) = draw_text(
            &mut img,
            100.0,
            20.0,
            "Hybrid A*",
            &TextStyle::new(2.0, [0, 0, 0]),
            Anchor::Center,
        );
        let mut dark = 0;
        for y in 0..40 {
            for x in 0..200 {
                if img.get(x, y).unwrap()[0] < 128 {
                    dark += 1;
                    assert!(x as i64 >= x0 && (x as i64) < x0 + w as i64);
                    assert!(y as i64 >= y0 && (y as i64) < y0 + h as i64);
                }
            }
        }
        assert!(dark > 100, "only {dark} dark pixels");
    }

    #[test]
    fn rotation_swaps_the_box() {
        let m = rasterize("km", 1.5);
        let r = m.rotated_ccw();
        assert_eq!((r.width, r.height), (m.height, m.width));
        let s: f32 = m.coverage.iter().sum();
        let t: f32 = r.coverage.iter().sum();
        assert!((s - t).abs() < 1e-3);
        assert!(m.dilated(2).coverage.iter().sum::<f32>() > s);
    }

    #[test]
    fn latin1_symbols_have_glyphs() {
        for c in ['°', '×', '±'] {
            assert!(ink_columns(&glyph(c)).is_some(), "{c}");
        }
    }
}
