//! Antialiased 2D primitives: thick (optionally dashed) polylines, discs, rings, rectangles,
//! polygons and point markers.
//!
//! # Method
//! Strokes are rendered by coverage: for every pixel in a segment's bounding box the distance
//! `d` from the pixel centre to the segment gives the coverage `clamp(w/2 + 0.5 - d, 0, 1)`
//! (a one-pixel linear ramp, i.e. a box-filtered edge). A polyline first accumulates the
//! **maximum** coverage of its segments in a scratch mask, then blends once, so translucent lines
//! have no dark spots at the joints. Dashes are decided per pixel from the arclength of its
//! nearest point on the polyline. Polygons are filled with 4x4 supersampled even-odd tests.
//!
//! Units: image pixels, `(x, y)` with y down; pixel `(i, j)` covers `[i, i+1) x [j, j+1)`, so its
//! centre is `(i + 0.5, j + 0.5)`.

use super::image::{Image, Rgb};

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    /// Colour.
    pub color: Rgb,
    /// Line width in pixels.
    pub width_px: f64,
    /// Opacity in [0, 1].
    pub alpha: f64,
    /// Optional dash pattern `(on_px, off_px)` along the line.
    pub dash: Option<(f64, f64)>,
}

impl Stroke {
    /// A solid opaque stroke.
    pub fn solid(color: Rgb, width_px: f64) -> Self {
        Self {
            color,
            width_px,
            alpha: 1.0,
            dash: None,
        }
    }

    /// The same stroke with opacity `alpha`.
    pub fn with_alpha(mut self, alpha: f64) -> Self {
        self.alpha = alpha;
        self
    }

    /// The same stroke dashed `on_px` on, `off_px` off.
    pub fn dashed(mut self, on_px: f64, off_px: f64) -> Self {
        self.dash = Some((on_px, off_px));
        self
    }
}

/// Distance from `p` to segment `a`-`b` and the parameter `t` in [0, 1] of the nearest point.
#[inline]
fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx, a.1 + t * dy);
    ((p.0 - qx).hypot(p.1 - qy), t)
}

/// Strokes a polyline. Points that are not finite split the line.
pub fn polyline(img: &mut Image, pts: &[(f64, f64)], stroke: &Stroke) {
    polyline_where(img, pts, stroke, |_, _, _, _| true);
}

/// Strokes a polyline, drawing a pixel only where `visible(px, py, segment, t)` holds
/// (`segment` indexes `pts`, `t` in [0, 1] along it). Used for depth-tested 3D lines.
pub fn polyline_where(
    img: &mut Image,
    pts: &[(f64, f64)],
    stroke: &Stroke,
    mut visible: impl FnMut(i64, i64, usize, f64) -> bool,
) {
    if pts.len() < 2
        || stroke.width_px.is_nan()
        || stroke.width_px <= 0.0
        || stroke.alpha.is_nan()
        || stroke.alpha <= 0.0
    {
        return;
    }
    let hw = stroke.width_px / 2.0;
    let pad = hw + 1.0;
    // Bounding box of the finite points, clipped to the image.
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &(x, y) in pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return;
    }
    let bx0 = ((x0 - pad).floor().max(0.0)) as i64;
    let by0 = ((y0 - pad).floor().max(0.0)) as i64;
    let bx1 = ((x1 + pad).ceil().min(img.width() as f64)) as i64;
    let by1 = ((y1 + pad).ceil().min(img.height() as f64)) as i64;
    if bx1 <= bx0 || by1 <= by0 {
        return;
    }
    let bw = (bx1 - bx0) as usize;
    let bh = (by1 - by0) as usize;
    let mut cov = vec![0f32; bw * bh];
    let mut s0 = 0.0;
    for (i, w) in pts.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            continue;
        }
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let sx0 = ((a.0.min(b.0) - pad).floor() as i64).max(bx0);
        let sy0 = ((a.1.min(b.1) - pad).floor() as i64).max(by0);
        let sx1 = ((a.0.max(b.0) + pad).ceil() as i64).min(bx1);
        let sy1 = ((a.1.max(b.1) + pad).ceil() as i64).min(by1);
        for py in sy0..sy1 {
            for px in sx0..sx1 {
                let (d, t) = seg_dist((px as f64 + 0.5, py as f64 + 0.5), a, b);
                let c = (hw + 0.5 - d).clamp(0.0, 1.0);
                if c <= 0.0 {
                    continue;
                }
                if let Some((on, off)) = stroke.dash {
                    let period = on + off;
                    if period > 0.0 && (s0 + t * len).rem_euclid(period) > on {
                        continue;
                    }
                }
                let k = (py - by0) as usize * bw + (px - bx0) as usize;
                if c as f32 > cov[k] && visible(px, py, i, t) {
                    cov[k] = c as f32;
                }
            }
        }
        s0 += len;
    }
    for y in 0..bh {
        for x in 0..bw {
            let c = cov[y * bw + x];
            if c > 0.0 {
                img.blend(
                    bx0 + x as i64,
                    by0 + y as i64,
                    stroke.color,
                    f64::from(c) * stroke.alpha,
                );
            }
        }
    }
}

/// Strokes one segment.
pub fn line(img: &mut Image, a: (f64, f64), b: (f64, f64), stroke: &Stroke) {
    polyline(img, &[a, b], stroke);
}

/// Fills a disc of radius `r` centred at `(cx, cy)`.
pub fn fill_circle(img: &mut Image, cx: f64, cy: f64, r: f64, color: Rgb, alpha: f64) {
    let x0 = (cx - r - 1.0).floor() as i64;
    let x1 = (cx + r + 1.0).ceil() as i64;
    let y0 = (cy - r - 1.0).floor() as i64;
    let y1 = (cy + r + 1.0).ceil() as i64;
    for py in y0..y1 {
        for px in x0..x1 {
            let d = (px as f64 + 0.5 - cx).hypot(py as f64 + 0.5 - cy);
            let c = (r + 0.5 - d).clamp(0.0, 1.0);
            if c > 0.0 {
                img.blend(px, py, color, c * alpha);
            }
        }
    }
}

/// Strokes a circle of radius `r` with line width `width_px`.
pub fn ring(img: &mut Image, cx: f64, cy: f64, r: f64, width_px: f64, color: Rgb) {
    let hw = width_px / 2.0;
    let ext = r + hw + 1.0;
    for py in (cy - ext).floor() as i64..(cy + ext).ceil() as i64 {
        for px in (cx - ext).floor() as i64..(cx + ext).ceil() as i64 {
            let d = ((px as f64 + 0.5 - cx).hypot(py as f64 + 0.5 - cy) - r).abs();
            let c = (hw + 0.5 - d).clamp(0.0, 1.0);
            if c > 0.0 {
                img.blend(px, py, color, c);
            }
        }
    }
}

/// Fills the axis-aligned rectangle `[x, x + w) x [y, y + h)` (whole pixels).
pub fn fill_rect(img: &mut Image, x: i64, y: i64, w: i64, h: i64, color: Rgb, alpha: f64) {
    let x0 = x.max(0);
    let y0 = y.max(0);
    let x1 = (x + w).min(img.width() as i64);
    let y1 = (y + h).min(img.height() as i64);
    for py in y0..y1 {
        for px in x0..x1 {
            if alpha >= 1.0 {
                img.put(px, py, color);
            } else {
                img.blend(px, py, color, alpha);
            }
        }
    }
}

/// Strokes the 1-pixel outline of the rectangle `[x, x + w) x [y, y + h)`.
pub fn rect_outline(img: &mut Image, x: i64, y: i64, w: i64, h: i64, color: Rgb) {
    if w <= 0 || h <= 0 {
        return;
    }
    fill_rect(img, x, y, w, 1, color, 1.0);
    fill_rect(img, x, y + h - 1, w, 1, color, 1.0);
    fill_rect(img, x, y, 1, h, color, 1.0);
    fill_rect(img, x + w - 1, y, 1, h, color, 1.0);
}

/// Fills a polygon (even-odd rule, 4x4 supersampled edges).
pub fn fill_polygon(img: &mut Image, pts: &[(f64, f64)], color: Rgb, alpha: f64) {
    if pts.len() < 3 {
        return;
    }
    let x0 = pts.iter().map(|p| p.0).fold(f64::MAX, f64::min).floor() as i64;
    let x1 = pts.iter().map(|p| p.0).fold(f64::MIN, f64::max).ceil() as i64;
    let y0 = pts.iter().map(|p| p.1).fold(f64::MAX, f64::min).floor() as i64;
    let y1 = pts.iter().map(|p| p.1).fold(f64::MIN, f64::max).ceil() as i64;
    let x0 = x0.max(0);
    let y0 = y0.max(0);
    let x1 = x1.min(img.width() as i64);
    let y1 = y1.min(img.height() as i64);
    let inside = |x: f64, y: f64| {
        let mut c = false;
        let n = pts.len();
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + n - 1) % n]);
            if (a.1 > y) != (b.1 > y) && x < (b.0 - a.0) * (y - a.1) / (b.1 - a.1) + a.0 {
                c = !c;
            }
        }
        c
    };
    for py in y0..y1 {
        for px in x0..x1 {
            let mut hits = 0;
            for sy in 0..4 {
                for sx in 0..4 {
                    if inside(
                        px as f64 + (sx as f64 + 0.5) / 4.0,
                        py as f64 + (sy as f64 + 0.5) / 4.0,
                    ) {
                        hits += 1;
                    }
                }
            }
            if hits > 0 {
                img.blend(px, py, color, alpha * f64::from(hits) / 16.0);
            }
        }
    }
}

/// Point-marker shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerShape {
    /// A disc.
    Circle,
    /// A square.
    Square,
    /// A diamond (square rotated 45°).
    Diamond,
    /// An upward triangle.
    Triangle,
    /// A five-pointed star.
    Star,
}

/// Vertices of a marker outline of "radius" `r` at `(cx, cy)` (not used for circles).
fn marker_polygon(shape: MarkerShape, cx: f64, cy: f64, r: f64) -> Vec<(f64, f64)> {
    match shape {
        MarkerShape::Circle => Vec::new(),
        MarkerShape::Square => {
            let h = r * 0.85;
            vec![
                (cx - h, cy - h),
                (cx + h, cy - h),
                (cx + h, cy + h),
                (cx - h, cy + h),
            ]
        }
        MarkerShape::Diamond => vec![(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)],
        MarkerShape::Triangle => {
            let k = 3f64.sqrt() / 2.0;
            vec![
                (cx, cy - r),
                (cx + k * r, cy + 0.5 * r),
                (cx - k * r, cy + 0.5 * r),
            ]
        }
        MarkerShape::Star => (0..10)
            .map(|i| {
                let a = std::f64::consts::PI * f64::from(i) / 5.0;
                let rr = if i % 2 == 0 { r * 1.15 } else { r * 0.48 };
                (cx + rr * a.sin(), cy - rr * a.cos())
            })
            .collect(),
    }
}

/// Draws a filled marker of size `r` (pixels, about the circumradius) with an outline.
pub fn marker(
    img: &mut Image,
    shape: MarkerShape,
    cx: f64,
    cy: f64,
    r: f64,
    fill: Rgb,
    outline: Rgb,
) {
    if shape == MarkerShape::Circle {
        fill_circle(img, cx, cy, r + 1.2, outline, 1.0);
        fill_circle(img, cx, cy, r - 0.3, fill, 1.0);
        return;
    }
    let poly = marker_polygon(shape, cx, cy, r);
    let mut closed = poly.clone();
    closed.push(poly[0]);
    polyline(img, &closed, &Stroke::solid(outline, 3.0));
    fill_polygon(img, &poly, fill, 1.0);
    polyline(img, &closed, &Stroke::solid(outline, 1.2));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(img: &Image, c: Rgb) -> usize {
        img.pixels().iter().filter(|p| **p == c).count()
    }

    #[test]
    fn thick_line_covers_its_width() {
        let mut img = Image::new(50, 20, [255, 255, 255]);
        line(
            &mut img,
            (5.0, 10.0),
            (45.0, 10.0),
            &Stroke::solid([0, 0, 0], 3.0),
        );
        // Rows 9..=10 (centres 9.5, 10.5) are fully inside a 3-px line centred on y = 10.
        for x in 8..42 {
            assert_eq!(img.get(x, 9), Some([0, 0, 0]));
            assert_eq!(img.get(x, 10), Some([0, 0, 0]));
            assert_eq!(img.get(x, 3), Some([255, 255, 255]));
        }
    }

    #[test]
    fn dashes_leave_gaps() {
        let mut solid = Image::new(100, 10, [255, 255, 255]);
        let mut dashed = solid.clone();
        let s = Stroke::solid([0, 0, 0], 2.0);
        line(&mut solid, (0.0, 5.0), (100.0, 5.0), &s);
        line(&mut dashed, (0.0, 5.0), (100.0, 5.0), &s.dashed(5.0, 5.0));
        let a = count(&solid, [0, 0, 0]);
        let b = count(&dashed, [0, 0, 0]);
        assert!(b > a / 3 && b < 2 * a / 3, "{a} {b}");
    }

    #[test]
    fn polygon_and_markers_fill() {
        let mut img = Image::new(40, 40, [255, 255, 255]);
        fill_polygon(
            &mut img,
            &[(10.0, 10.0), (30.0, 10.0), (30.0, 30.0), (10.0, 30.0)],
            [255, 0, 0],
            1.0,
        );
        assert_eq!(count(&img, [255, 0, 0]), 400);
        for shape in [
            MarkerShape::Circle,
            MarkerShape::Square,
            MarkerShape::Diamond,
            MarkerShape::Triangle,
            MarkerShape::Star,
        ] {
            let mut m = Image::new(30, 30, [255, 255, 255]);
            marker(&mut m, shape, 15.0, 15.0, 8.0, [0, 200, 0], [0, 0, 0]);
            assert!(count(&m, [0, 200, 0]) > 20, "{shape:?}");
            assert_eq!(m.get(15, 15), Some([0, 200, 0]), "{shape:?}");
        }
    }

    #[test]
    fn masked_polyline_respects_visibility() {
        let mut img = Image::new(50, 10, [255, 255, 255]);
        polyline_where(
            &mut img,
            &[(0.0, 5.0), (50.0, 5.0)],
            &Stroke::solid([0, 0, 0], 2.0),
            |x, _, _, _| x < 25,
        );
        assert_eq!(img.get(10, 5), Some([0, 0, 0]));
        assert_eq!(img.get(40, 5), Some([255, 255, 255]));
    }
}
