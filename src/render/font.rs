//! Text: the embedded DejaVu Sans (regular and bold, Bitstream Vera licence, see
//! `assets/fonts/LICENSE-DejaVu.txt`) through ab_glyph, for measuring lines (with kerning), for
//! rasterising glyphs in the PNG backend, and for fitting titles (wrap, then shrink).
//!
//! Sizes are the font's em in pixels, the same number the SVG writes as `font-size`.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, GlyphId, PxScale, ScaleFont, point};

/// The family the SVG asks for (the embedded font first).
pub const SVG_FONT_FAMILY: &str = "'DejaVu Sans', Verdana, 'Bitstream Vera Sans', sans-serif";

/// Font weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FontWeight {
    /// DejaVu Sans.
    Regular,
    /// DejaVu Sans Bold.
    Bold,
}

static REGULAR: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static BOLD: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-Bold.ttf");

/// The embedded font of `weight`.
pub fn face(weight: FontWeight) -> &'static FontRef<'static> {
    static R: OnceLock<FontRef<'static>> = OnceLock::new();
    static B: OnceLock<FontRef<'static>> = OnceLock::new();
    let (cell, bytes) = match weight {
        FontWeight::Regular => (&R, REGULAR),
        FontWeight::Bold => (&B, BOLD),
    };
    cell.get_or_init(|| FontRef::try_from_slice(bytes).expect("the embedded font parses"))
}

/// The ab_glyph scale giving an em of `size` pixels.
pub fn px_scale(size: f32, weight: FontWeight) -> PxScale {
    let f = face(weight);
    let upem = f.units_per_em().unwrap_or(2048.0);
    PxScale::from(size * f.height_unscaled() / upem)
}

/// Vertical metrics of a line (pixels; `descent` is negative).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineMetrics {
    /// Baseline to the top of the line.
    pub ascent: f32,
    /// Baseline to the bottom of the line (negative).
    pub descent: f32,
}

/// Line metrics at `size`.
pub fn metrics(size: f32, weight: FontWeight) -> LineMetrics {
    let s = face(weight).as_scaled(px_scale(size, weight));
    LineMetrics {
        ascent: s.ascent(),
        descent: s.descent(),
    }
}

/// Line height (ascent − descent) at `size`.
pub fn line_height(size: f32, weight: FontWeight) -> f32 {
    let m = metrics(size, weight);
    m.ascent - m.descent
}

/// Glyph ids and pen positions (x along the baseline) of one line.
pub fn layout(text: &str, size: f32, weight: FontWeight) -> (Vec<(GlyphId, f32)>, f32) {
    let f = face(weight);
    let s = f.as_scaled(px_scale(size, weight));
    let mut out = Vec::with_capacity(text.len());
    let mut x = 0.0;
    let mut prev: Option<GlyphId> = None;
    for ch in text.chars() {
        if ch.is_control() {
            continue;
        }
        let id = s.glyph_id(ch);
        if let Some(p) = prev {
            x += s.kern(p, id);
        }
        out.push((id, x));
        x += s.h_advance(id);
        prev = Some(id);
    }
    (out, x)
}

/// Advance width of one line in pixels.
pub fn text_width(text: &str, size: f32, weight: FontWeight) -> f32 {
    layout(text, size, weight).1
}

/// Calls `put(x, y, coverage)` for every pixel the line covers, with the baseline origin at
/// `(0, 0)` (x right, y down).
pub fn rasterize(text: &str, size: f32, weight: FontWeight, mut put: impl FnMut(i32, i32, f32)) {
    let f = face(weight);
    let scale = px_scale(size, weight);
    let (glyphs, _) = layout(text, size, weight);
    for (id, x) in glyphs {
        let g = id.with_scale_and_position(scale, point(x, 0.0));
        if let Some(og) = f.outline_glyph(g) {
            let b = og.px_bounds();
            let (bx, by) = (b.min.x as i32, b.min.y as i32);
            og.draw(|gx, gy, c| {
                if c > 0.0 {
                    put(bx + gx as i32, by + gy as i32, c.min(1.0));
                }
            });
        }
    }
}

/// Lines of `text` at `size` no wider than `max_width` where words allow (greedy wrap).
pub fn wrap(text: &str, size: f32, weight: FontWeight, max_width: f32) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in text.split_whitespace() {
        let cand = if cur.is_empty() {
            word.to_string()
        } else {
            format!("{cur} {word}")
        };
        if cur.is_empty() || text_width(&cand, size, weight) <= max_width {
            cur = cand;
        } else {
            lines.push(std::mem::replace(&mut cur, word.to_string()));
        }
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

/// Fits `text` into `max_width`: one line at `size` if it fits, else wrapped into at most
/// `max_lines` lines, else shrunk (down to a tenth) until the wrapped lines fit. Returns the
/// size and the lines; every line is at most `max_width` wide unless a single word is wider
/// than `max_width` at a tenth of `size`.
pub fn fit(
    text: &str,
    size: f32,
    weight: FontWeight,
    max_width: f32,
    max_lines: usize,
) -> (f32, Vec<String>) {
    let max_lines = max_lines.max(1);
    let mut s = size;
    loop {
        let lines = wrap(text, s, weight, max_width);
        let widest = lines
            .iter()
            .map(|l| text_width(l, s, weight))
            .fold(0.0, f32::max);
        if (lines.len() <= max_lines && widest <= max_width) || s <= size * 0.1 {
            return (s, lines);
        }
        s *= 0.92;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_grow_with_text_and_size() {
        let a = text_width("Valley", 12.0, FontWeight::Regular);
        let b = text_width("Valley floor", 12.0, FontWeight::Regular);
        let c = text_width("Valley", 24.0, FontWeight::Regular);
        assert!(
            a > 20.0 && b > a && (c / a - 2.0).abs() < 0.05,
            "{a} {b} {c}"
        );
        assert!(text_width("Valley", 12.0, FontWeight::Bold) > a);
        let m = metrics(10.0, FontWeight::Regular);
        assert!(m.ascent > 7.0 && m.descent < -1.0, "{m:?}");
    }

    #[test]
    fn glyphs_cover_pixels_near_the_baseline() {
        let mut n = 0;
        let (mut ymin, mut ymax) = (i32::MAX, i32::MIN);
        rasterize("Hg", 20.0, FontWeight::Regular, |_, y, _| {
            n += 1;
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        });
        assert!(n > 50);
        assert!(
            (-20..-10).contains(&ymin) && (1..=6).contains(&ymax),
            "{ymin} {ymax}"
        );
    }

    #[test]
    fn fit_wraps_then_shrinks_never_wider() {
        let t = "San Gabriel Mountains, Big Tujunga Canyon — hybrid-astar — elevation profile";
        let (s, lines) = fit(t, 20.0, FontWeight::Bold, 300.0, 2);
        assert!(lines.len() <= 2 && s < 20.0);
        for l in &lines {
            assert!(text_width(l, s, FontWeight::Bold) <= 300.0);
        }
        assert_eq!(lines.join(" "), t);
        let (s1, l1) = fit("short", 20.0, FontWeight::Bold, 300.0, 2);
        assert_eq!((s1, l1.len()), (20.0, 1));
    }
}
