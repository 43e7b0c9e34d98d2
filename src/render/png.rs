//! The raster backend: draws a [`Figure`] on a tiny-skia pixmap (anti-aliased paths with round
//! caps and joins, rasters, clips) and its text with the embedded TrueType font.

use tiny_skia::{
    FillRule, LineCap, LineJoin, Mask, Paint, PathBuilder, Pixmap, PixmapPaint, Rect, StrokeDash,
    Transform,
};

use super::figure::{Color, Element, Figure, Stroke, Text};
use super::font;

fn paint(c: Color) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(
        c.rgb[0],
        c.rgb[1],
        c.rgb[2],
        (c.alpha.clamp(0.0, 1.0) * 255.0).round() as u8,
    );
    p.anti_alias = true;
    p
}

fn ts_stroke(s: &Stroke) -> tiny_skia::Stroke {
    tiny_skia::Stroke {
        width: s.width.max(0.0),
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        dash: s
            .dash
            .and_then(|(on, off)| StrokeDash::new(vec![on.max(0.1), off.max(0.1)], 0.0)),
        ..tiny_skia::Stroke::default()
    }
}

fn finite(p: (f32, f32)) -> bool {
    p.0.is_finite() && p.1.is_finite() && p.0.abs() < 1e6 && p.1.abs() < 1e6
}

/// Draws the figure.
pub fn draw(fig: &Figure) -> Pixmap {
    let mut pm = Pixmap::new(fig.width, fig.height).expect("sides are in [1, 8192]");
    let b = fig.background;
    pm.fill(tiny_skia::Color::from_rgba8(b[0], b[1], b[2], 255));
    draw_all(&mut pm, &fig.elements, None);
    pm
}

fn draw_all(pm: &mut Pixmap, elements: &[Element], mask: Option<&Mask>) {
    for e in elements {
        match e {
            Element::Raster { x, y, scale, image } => {
                if image.width == 0 || image.height == 0 {
                    continue;
                }
                let Some(mut src) = Pixmap::new(image.width as u32, image.height as u32) else {
                    continue;
                };
                for (d, s) in src.data_mut().chunks_exact_mut(4).zip(&image.pixels) {
                    d.copy_from_slice(&[s[0], s[1], s[2], 255]);
                }
                let quality = if (*scale - 1.0).abs() < 1e-6 {
                    tiny_skia::FilterQuality::Nearest
                } else {
                    tiny_skia::FilterQuality::Bilinear
                };
                let pp = PixmapPaint {
                    quality,
                    ..PixmapPaint::default()
                };
                let t = Transform::from_row(*scale, 0.0, 0.0, *scale, *x, *y);
                pm.draw_pixmap(0, 0, src.as_ref(), &pp, t, mask);
            }
            Element::Path {
                points,
                closed,
                fill,
                stroke,
            } => {
                let mut pb = PathBuilder::new();
                let mut started = false;
                for &p in points {
                    if !finite(p) {
                        continue;
                    }
                    if started {
                        pb.line_to(p.0, p.1);
                    } else {
                        pb.move_to(p.0, p.1);
                        started = true;
                    }
                }
                if *closed {
                    pb.close();
                }
                let Some(path) = pb.finish() else { continue };
                if let (Some(f), true) = (fill, *closed) {
                    pm.fill_path(
                        &path,
                        &paint(*f),
                        FillRule::Winding,
                        Transform::identity(),
                        mask,
                    );
                }
                if let Some(s) = stroke {
                    pm.stroke_path(
                        &path,
                        &paint(s.color),
                        &ts_stroke(s),
                        Transform::identity(),
                        mask,
                    );
                }
            }
            Element::Circle {
                cx,
                cy,
                r,
                fill,
                stroke,
            } => {
                let Some(path) = PathBuilder::from_circle(*cx, *cy, r.max(0.01)) else {
                    continue;
                };
                if let Some(f) = fill {
                    pm.fill_path(
                        &path,
                        &paint(*f),
                        FillRule::Winding,
                        Transform::identity(),
                        mask,
                    );
                }
                if let Some(s) = stroke {
                    pm.stroke_path(
                        &path,
                        &paint(s.color),
                        &ts_stroke(s),
                        Transform::identity(),
                        mask,
                    );
                }
            }
            Element::Text(t) => draw_text(pm, t),
            Element::Clip { rect, children } => {
                let Some(mut m) = Mask::new(pm.width(), pm.height()) else {
                    continue;
                };
                if let Some(r) = Rect::from_xywh(rect.0, rect.1, rect.2, rect.3) {
                    m.fill_path(
                        &PathBuilder::from_rect(r),
                        FillRule::Winding,
                        false,
                        Transform::identity(),
                    );
                }
                draw_all(pm, children, Some(&m));
            }
        }
    }
}

/// Blends `rgb` at coverage `a` into an opaque pixmap pixel.
#[inline]
fn blend(pm: &mut Pixmap, x: i32, y: i32, rgb: [u8; 3], a: f32) {
    if x < 0 || y < 0 || x >= pm.width() as i32 || y >= pm.height() as i32 || a <= 0.0 {
        return;
    }
    let w = pm.width() as usize;
    let i = (y as usize * w + x as usize) * 4;
    let d = &mut pm.data_mut()[i..i + 4];
    let a = a.min(1.0);
    for k in 0..3 {
        d[k] = (f32::from(d[k]) * (1.0 - a) + f32::from(rgb[k]) * a).round() as u8;
    }
    d[3] = (f32::from(d[3]) * (1.0 - a) + 255.0 * a).round() as u8;
}

fn draw_text(pm: &mut Pixmap, t: &Text) {
    let (dx, dy, _) = t.origin();
    // Glyph pixel (u, v) relative to the baseline origin -> figure pixel.
    let (ox, oy) = (t.x.round() as i32, t.y.round() as i32);
    let (dx, dy) = (dx.round() as i32, dy.round() as i32);
    let to_fig = |u: i32, v: i32| -> (i32, i32) {
        let (u, v) = (u + dx, v + dy);
        if t.vertical {
            (ox + v, oy - u)
        } else {
            (ox + u, oy + v)
        }
    };
    let mut cov: Vec<(i32, i32, f32)> = Vec::new();
    font::rasterize(&t.text, t.size, t.weight, |u, v, c| cov.push((u, v, c)));
    if let Some((halo, r)) = t.halo {
        let r = r.max(0.5);
        let ri = r.ceil() as i32;
        let mut acc: std::collections::HashMap<(i32, i32), f32> = std::collections::HashMap::new();
        for &(u, v, c) in &cov {
            for dv in -ri..=ri {
                for du in -ri..=ri {
                    let d = ((du * du + dv * dv) as f32).sqrt();
                    let w = (r + 0.5 - d).clamp(0.0, 1.0) * c;
                    if w > 0.0 {
                        let e = acc.entry((u + du, v + dv)).or_insert(0.0);
                        *e = e.max(w);
                    }
                }
            }
        }
        for ((u, v), a) in acc {
            let (x, y) = to_fig(u, v);
            blend(pm, x, y, halo, (a * 1.6).min(0.9));
        }
    }
    for (u, v, c) in cov {
        let (x, y) = to_fig(u, v);
        blend(pm, x, y, t.color, c);
    }
}

#[cfg(test)]
mod tests {
    use super::super::figure::{Anchor, VAlign};
    use super::*;

    #[test]
    fn paths_text_and_clips_draw_where_asked() {
        let mut f = Figure::new(120, 80, [255, 255, 255]);
        f.push(Element::Clip {
            rect: (0.0, 0.0, 60.0, 80.0),
            children: vec![Element::Path {
                points: vec![(0.0, 10.0), (120.0, 10.0)],
                closed: false,
                fill: None,
                stroke: Some(Stroke::new([255, 0, 0], 4.0)),
            }],
        });
        f.text(
            Text::new("Hi", 60.0, 60.0, 20.0, [0, 0, 0]).anchored(Anchor::Middle, VAlign::Middle),
        );
        let img = f.to_image();
        assert_eq!(img.get(30, 10), Some([255, 0, 0]));
        assert_eq!(img.get(90, 10), Some([255, 255, 255]), "clipped");
        let dark = (45..75)
            .flat_map(|x| (50..70).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get(x, y).unwrap()[0] < 100)
            .count();
        assert!(dark > 20, "text drawn: {dark}");
    }
}
