//! The vector backend: a [`Figure`] as SVG 1.1. Paths and circles are vector elements, text is
//! `<text>` at the same baseline origin as the PNG (so it stays selectable and sharp), and
//! rasters (relief, the 3D terrain) are embedded as base64 PNG images.

use std::fmt::Write;

use base64::Engine;

use super::figure::{Color, Element, Figure, Stroke, Text};
use super::font::{self, FontWeight};

fn num(v: f32) -> String {
    let r = (v * 100.0).round() / 100.0;
    if r == r.trunc() {
        format!("{}", r as i64)
    } else {
        format!("{r}")
    }
}

fn rgb(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// XML-escapes text and attribute values.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if c.is_control() => {}
            c => o.push(c),
        }
    }
    o
}

fn fill_attr(fill: Option<Color>) -> String {
    match fill {
        Some(c) if c.alpha < 1.0 => {
            format!(r#" fill="{}" fill-opacity="{}""#, rgb(c.rgb), num(c.alpha))
        }
        Some(c) => format!(r#" fill="{}""#, rgb(c.rgb)),
        None => r#" fill="none""#.to_string(),
    }
}

fn stroke_attr(s: Option<&Stroke>) -> String {
    let Some(s) = s else { return String::new() };
    let mut o = format!(
        r#" stroke="{}" stroke-width="{}" stroke-linecap="round" stroke-linejoin="round""#,
        rgb(s.color.rgb),
        num(s.width)
    );
    if s.color.alpha < 1.0 {
        let _ = write!(o, r#" stroke-opacity="{}""#, num(s.color.alpha));
    }
    if let Some((on, off)) = s.dash {
        let _ = write!(o, r#" stroke-dasharray="{} {}""#, num(on), num(off));
    }
    o
}

fn text_elem(out: &mut String, t: &Text) {
    let (dx, dy, _) = t.origin();
    // The baseline start, written with text-anchor="start" so both backends agree exactly.
    let weight = match t.weight {
        FontWeight::Regular => "",
        FontWeight::Bold => r#" font-weight="bold""#,
    };
    let halo = t
        .halo
        .map(|(c, r)| {
            format!(
                r#" stroke="{}" stroke-width="{}" stroke-linejoin="round" stroke-opacity="0.9" paint-order="stroke""#,
                rgb(c),
                num(2.0 * r)
            )
        })
        .unwrap_or_default();
    let (x, y, transform) = if t.vertical {
        (
            t.x + dy,
            t.y - dx,
            format!(
                r#" transform="rotate(-90 {} {})""#,
                num(t.x + dy),
                num(t.y - dx)
            ),
        )
    } else {
        (t.x + dx, t.y + dy, String::new())
    };
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" font-size="{}"{weight} fill="{}"{halo}{transform}>{}</text>"#,
        num(x),
        num(y),
        num(t.size),
        rgb(t.color),
        escape(&t.text)
    );
}

fn write_all(out: &mut String, elements: &[Element], clip_id: &mut usize) {
    for e in elements {
        match e {
            Element::Raster { x, y, scale, image } => {
                let Some(img) =
                    super::Image::from_pixels(image.width, image.height, image.pixels.clone())
                else {
                    continue;
                };
                let Ok(bytes) = img.encode_png() else {
                    continue;
                };
                let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
                let _ = writeln!(
                    out,
                    r#"<image x="{}" y="{}" width="{}" height="{}" preserveAspectRatio="none" xlink:href="data:image/png;base64,{b64}"/>"#,
                    num(*x),
                    num(*y),
                    num(image.width as f32 * scale),
                    num(image.height as f32 * scale)
                );
            }
            Element::Path {
                points,
                closed,
                fill,
                stroke,
            } => {
                let mut d = String::with_capacity(points.len() * 12);
                for (i, p) in points
                    .iter()
                    .filter(|p| p.0.is_finite() && p.1.is_finite())
                    .enumerate()
                {
                    let _ = write!(
                        d,
                        "{}{} {}",
                        if i == 0 { "M" } else { "L" },
                        num(p.0),
                        num(p.1)
                    );
                }
                if d.is_empty() {
                    continue;
                }
                if *closed {
                    d.push('Z');
                }
                let f = if *closed { *fill } else { None };
                let _ = writeln!(
                    out,
                    r#"<path d="{d}"{}{}/>"#,
                    fill_attr(f),
                    stroke_attr(stroke.as_ref())
                );
            }
            Element::Circle {
                cx,
                cy,
                r,
                fill,
                stroke,
            } => {
                let _ = writeln!(
                    out,
                    r#"<circle cx="{}" cy="{}" r="{}"{}{}/>"#,
                    num(*cx),
                    num(*cy),
                    num(*r),
                    fill_attr(*fill),
                    stroke_attr(stroke.as_ref())
                );
            }
            Element::Text(t) => text_elem(out, t),
            Element::Clip { rect, children } => {
                *clip_id += 1;
                let id = *clip_id;
                let _ = writeln!(
                    out,
                    r#"<clipPath id="clip{id}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
                    num(rect.0),
                    num(rect.1),
                    num(rect.2),
                    num(rect.3)
                );
                let _ = writeln!(out, r#"<g clip-path="url(#clip{id})">"#);
                write_all(out, children, clip_id);
                out.push_str("</g>\n");
            }
        }
    }
}

/// The SVG document of `fig`.
pub fn write(fig: &Figure) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" version="1.1" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="{}">
<rect x="0" y="0" width="{w}" height="{h}" fill="{}"/>"#,
        escape(font::SVG_FONT_FAMILY),
        rgb(fig.background),
        w = fig.width,
        h = fig.height,
    );
    let mut clip_id = 0;
    write_all(&mut out, &fig.elements, &mut clip_id);
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::super::figure::{Anchor, VAlign};
    use super::*;

    #[test]
    fn svg_has_paths_text_and_escapes() {
        let mut f = Figure::new(100, 50, [255, 255, 255]);
        f.line(
            vec![(0.0, 0.0), (10.5, 20.25)],
            Stroke::new([1, 2, 3], 2.0).dashed(4.0, 2.0),
        );
        f.text(
            Text::new("a < b & c", 50.0, 25.0, 12.0, [0, 0, 0])
                .anchored(Anchor::Middle, VAlign::Baseline),
        );
        let s = write(&f);
        assert!(s.contains(r#"d="M0 0L10.5 20.25""#), "{s}");
        assert!(s.contains("stroke-dasharray=\"4 2\""));
        assert!(s.contains(">a &lt; b &amp; c</text>"));
        assert!(s.contains(r#"y="25""#));
    }
}
