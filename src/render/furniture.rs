//! Picture furniture shared by every picture, built as [`Figure`] elements: titles that fit
//! (wrapped, then shrunk, never clipped), legends, colour bars, scale bars, a north arrow,
//! markers and "nice" axis ticks.
//!
//! Ticks follow the 1-2-2.5-5 rule: the step is the smallest of {1, 2, 2.5, 5, 10} x 10^k
//! giving at most the requested number of intervals. Scale bars use 1-2-5 lengths.

use super::figure::{Anchor, Color, Element, Figure, Stroke, Text, VAlign};
use super::font::{self, FontWeight};
use super::image::Rgb;
use super::style::Theme;

/// A tick step for `range` with at most `max_ticks` intervals (1-2-2.5-5 x 10^k).
pub fn nice_step(range: f64, max_ticks: usize) -> f64 {
    let max_ticks = max_ticks.max(1) as f64;
    if !(range.is_finite() && range > 0.0) {
        return 1.0;
    }
    let raw = range / max_ticks;
    let mag = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 2.5, 5.0, 10.0] {
        if m * mag >= raw * (1.0 - 1e-9) {
            return m * mag;
        }
    }
    10.0 * mag
}

/// Tick values: the multiples of [`nice_step`] inside `[lo, hi]`.
pub fn nice_ticks(lo: f64, hi: f64, max_ticks: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi < lo {
        return Vec::new();
    }
    if hi == lo {
        return vec![lo];
    }
    let step = nice_step(hi - lo, max_ticks);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// `v` printed with as many decimals as `step` needs.
pub fn format_number(v: f64, step: f64) -> String {
    let step = step.abs();
    let decimals = (0..=6usize)
        .find(|&d| {
            let k = step * 10f64.powi(d as i32);
            (k - k.round()).abs() < 1e-6 * k.max(1.0)
        })
        .unwrap_or(6);
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// The longest 1-2-5 length (m) not above `max_m`.
pub fn scale_bar_length_m(max_m: f64) -> f64 {
    if !(max_m.is_finite() && max_m > 0.0) {
        return 0.0;
    }
    let mag = 10f64.powf(max_m.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&l| l <= max_m)
        .unwrap_or(mag)
}

/// "500 m", "2 km", "2.5 km".
pub fn distance_label(m: f64) -> String {
    if m >= 1000.0 {
        let km = m / 1000.0;
        if (km - km.round()).abs() < 1e-9 {
            format!("{km:.0} km")
        } else {
            format!("{km} km")
        }
    } else {
        format!("{m:.0} m")
    }
}

/// Point-marker shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerShape {
    /// Start.
    Circle,
    /// Goal.
    Star,
    /// Via-point.
    Diamond,
    /// Threat.
    Triangle,
    /// Generic.
    Square,
}

/// Appends a filled, outlined marker of about radius `r` at `(cx, cy)`.
pub fn marker(
    fig: &mut Figure,
    shape: MarkerShape,
    cx: f32,
    cy: f32,
    r: f32,
    fill: Rgb,
    outline: Rgb,
) {
    let stroke = Some(Stroke::new(outline, (r * 0.22).max(1.2)));
    let poly: Vec<(f32, f32)> = match shape {
        MarkerShape::Circle => {
            fig.circle(cx, cy, r, Some(fill.into()), stroke);
            return;
        }
        MarkerShape::Star => (0..10)
            .map(|i| {
                let a = std::f32::consts::PI * i as f32 / 5.0;
                let rr = if i % 2 == 0 { r * 1.25 } else { r * 0.52 };
                (cx + rr * a.sin(), cy - rr * a.cos())
            })
            .collect(),
        MarkerShape::Diamond => vec![(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)],
        MarkerShape::Triangle => vec![
            (cx, cy - 1.1 * r),
            (cx + 0.95 * r, cy + 0.6 * r),
            (cx - 0.95 * r, cy + 0.6 * r),
        ],
        MarkerShape::Square => {
            let h = 0.85 * r;
            vec![
                (cx - h, cy - h),
                (cx + h, cy - h),
                (cx + h, cy + h),
                (cx - h, cy + h),
            ]
        }
    };
    fig.polygon(poly, Some(fill.into()), stroke);
}

/// A legend entry's symbol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Symbol {
    /// A line sample.
    Line {
        /// Colour.
        color: Color,
        /// Width in pixels.
        width_px: f32,
        /// Optional dash pattern `(on, off)` in pixels.
        dash: Option<(f32, f32)>,
    },
    /// A point marker.
    Marker {
        /// Shape.
        shape: MarkerShape,
        /// Fill colour.
        fill: Rgb,
        /// Outline colour.
        outline: Rgb,
    },
    /// A filled swatch.
    Patch {
        /// Fill.
        color: Color,
        /// Outline.
        outline: Option<Rgb>,
    },
}

/// One legend row.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendItem {
    /// Label text.
    pub label: String,
    /// Symbol drawn left of the label.
    pub symbol: Symbol,
}

impl LegendItem {
    /// A row with `label` and `symbol`.
    pub fn new(label: impl Into<String>, symbol: Symbol) -> Self {
        Self {
            label: label.into(),
            symbol,
        }
    }
    /// A line row.
    pub fn line(
        label: impl Into<String>,
        color: impl Into<Color>,
        width_px: f32,
        dash: Option<(f32, f32)>,
    ) -> Self {
        Self::new(
            label,
            Symbol::Line {
                color: color.into(),
                width_px,
                dash,
            },
        )
    }
    /// A swatch row.
    pub fn patch(label: impl Into<String>, color: Color, outline: Option<Rgb>) -> Self {
        Self::new(label, Symbol::Patch { color, outline })
    }
}

const SYMBOL_W: f32 = 34.0;
const PAD: f32 = 10.0;

fn row_height(theme: &Theme) -> f32 {
    font::line_height(theme.label_size as f32, FontWeight::Regular).max(14.0) + 6.0
}

/// Size `(width, height)` of the legend box for `items`, with an optional heading.
pub fn legend_size(items: &[LegendItem], heading: Option<&str>, theme: &Theme) -> (f32, f32) {
    let ls = theme.label_size as f32;
    let mut w = items
        .iter()
        .map(|i| font::text_width(&i.label, ls, FontWeight::Regular))
        .fold(0.0, f32::max)
        + SYMBOL_W
        + 8.0;
    let mut h = items.len() as f32 * row_height(theme);
    if let Some(t) = heading {
        w = w.max(font::text_width(t, ls, FontWeight::Bold));
        h += row_height(theme);
    }
    ((w + 2.0 * PAD).ceil(), (h + 2.0 * PAD - 4.0).ceil())
}

/// Appends a legend box with its top-left corner at `(x, y)`; returns its size.
pub fn legend(
    fig: &mut Figure,
    x: f32,
    y: f32,
    items: &[LegendItem],
    heading: Option<&str>,
    theme: &Theme,
) -> (f32, f32) {
    let (w, h) = legend_size(items, heading, theme);
    fig.rect(
        x,
        y,
        w,
        h,
        Some(Color::rgba(theme.panel, theme.panel_alpha as f32)),
        Some(Stroke::new(theme.grid, 1.0)),
    );
    let ls = theme.label_size as f32;
    let rh = row_height(theme);
    let mut cy = y + PAD + rh / 2.0 - 2.0;
    if let Some(t) = heading {
        fig.text(
            Text::new(t, x + PAD, cy, ls, theme.text)
                .anchored(Anchor::Start, VAlign::Middle)
                .bold(),
        );
        cy += rh;
    }
    for it in items {
        let sx = x + PAD;
        match it.symbol {
            Symbol::Line {
                color,
                width_px,
                dash,
            } => {
                let mut s = Stroke::new(color, width_px);
                s.dash = dash;
                fig.line(vec![(sx + 2.0, cy), (sx + SYMBOL_W - 4.0, cy)], s);
            }
            Symbol::Marker {
                shape,
                fill,
                outline,
            } => {
                marker(
                    fig,
                    shape,
                    sx + SYMBOL_W / 2.0 - 1.0,
                    cy,
                    6.0,
                    fill,
                    outline,
                );
            }
            Symbol::Patch { color, outline } => {
                fig.rect(
                    sx + 3.0,
                    cy - 6.0,
                    SYMBOL_W - 8.0,
                    12.0,
                    Some(color),
                    outline.map(|o| Stroke::new(o, 1.0)),
                );
            }
        }
        fig.text(
            Text::new(&it.label, sx + SYMBOL_W + 6.0, cy, ls, theme.text)
                .anchored(Anchor::Start, VAlign::Middle),
        );
        cy += rh;
    }
    (w, h)
}

/// Appends the title (bold) and an optional subtitle at the top of a `width`-pixel-wide picture,
/// fitted to `width - 2 × margin`: wrapped into at most two lines, then shrunk. Returns the y
/// below the block.
pub fn title_block(
    fig: &mut Figure,
    title: &str,
    subtitle: Option<&str>,
    width: f32,
    theme: &Theme,
) -> f32 {
    let m = theme.margin_px as f32;
    let avail = (width - 2.0 * m).max(10.0);
    let mut y = m * 0.75;
    let (ts, lines) = font::fit(title, theme.title_size as f32, FontWeight::Bold, avail, 2);
    for l in lines {
        fig.text(Text::new(l, m, y, ts, theme.text).bold());
        y += font::line_height(ts, FontWeight::Bold);
    }
    if let Some(s) = subtitle {
        y += 2.0;
        let (ss, lines) = font::fit(s, theme.label_size as f32, FontWeight::Regular, avail, 2);
        for l in lines {
            fig.text(Text::new(l, m, y, ss, theme.muted_text));
            y += font::line_height(ss, FontWeight::Regular);
        }
    }
    y + 10.0
}

/// Width of a vertical colour bar of `bar_w` with its tick labels and heading.
pub fn colorbar_width(lo: f64, hi: f64, bar_w: f32, heading: &str, theme: &Theme) -> f32 {
    let step = nice_step(hi - lo, 5);
    let tw = nice_ticks(lo, hi, 5)
        .iter()
        .map(|v| {
            font::text_width(
                &format_number(*v, step),
                theme.tick_size as f32,
                FontWeight::Regular,
            )
        })
        .fold(0.0, f32::max);
    (bar_w + 8.0 + tw).max(font::text_width(
        heading,
        theme.label_size as f32,
        FontWeight::Bold,
    ))
}

/// Height of the colour bar's heading row.
pub fn colorbar_heading_height(theme: &Theme) -> f32 {
    font::line_height(theme.label_size as f32, FontWeight::Bold) + 8.0
}

/// Appends a vertical colour bar (high at the top) with ticks in metres under `heading`, its
/// top-left at `(x, y)`; `ramp` maps [0, 1] to a colour.
#[allow(clippy::too_many_arguments)]
pub fn colorbar(
    fig: &mut Figure,
    x: f32,
    y: f32,
    bar_w: f32,
    bar_h: f32,
    lo: f64,
    hi: f64,
    heading: &str,
    ramp: impl Fn(f64) -> Rgb,
    theme: &Theme,
) {
    fig.text(Text::new(heading, x, y, theme.label_size as f32, theme.text).bold());
    let top = y + colorbar_heading_height(theme);
    let n = bar_h.max(2.0) as usize;
    let pixels: Vec<Rgb> = (0..n)
        .map(|i| ramp(1.0 - (i as f64 + 0.5) / n as f64))
        .collect();
    fig.push(Element::Raster {
        x,
        y: top,
        scale: 1.0,
        image: std::sync::Arc::new(super::figure::Raster {
            width: 1,
            height: n,
            pixels,
        }),
    });
    // A 1-px-wide raster stretched by a clip would be odd; draw the bar as bands instead.
    fig.elements.pop();
    let bands = 64;
    for i in 0..bands {
        let t0 = i as f32 / bands as f32;
        let c = ramp(1.0 - (f64::from(i) + 0.5) / f64::from(bands));
        fig.rect(
            x,
            top + t0 * bar_h,
            bar_w,
            bar_h / bands as f32 + 0.6,
            Some(c.into()),
            None,
        );
    }
    fig.rect(
        x,
        top,
        bar_w,
        bar_h,
        None,
        Some(Stroke::new(theme.frame, 1.0)),
    );
    let step = nice_step(hi - lo, 5);
    for v in nice_ticks(lo, hi, 5) {
        let ty = top + ((hi - v) / (hi - lo).max(1e-9)) as f32 * bar_h;
        fig.line(
            vec![(x + bar_w, ty), (x + bar_w + 4.0, ty)],
            Stroke::new(theme.frame, 1.0),
        );
        fig.text(
            Text::new(
                format_number(v, step),
                x + bar_w + 7.0,
                ty,
                theme.tick_size as f32,
                theme.muted_text,
            )
            .anchored(Anchor::Start, VAlign::Middle),
        );
    }
}

/// Appends a scale bar whose box has its bottom-left corner at `(x, y)`; at most `max_px` long.
pub fn scale_bar(fig: &mut Figure, x: f32, y: f32, px_per_m: f64, max_px: f32, theme: &Theme) {
    let len_m = scale_bar_length_m(f64::from(max_px) / px_per_m);
    if len_m <= 0.0 {
        return;
    }
    let len = (len_m * px_per_m) as f32;
    let ts = theme.tick_size as f32;
    let label = distance_label(len_m);
    let lw = font::text_width(&label, ts, FontWeight::Regular);
    let th = font::line_height(ts, FontWeight::Regular);
    let (w, h) = (len + lw / 2.0 + 24.0, th + 24.0);
    fig.rect(
        x,
        y - h,
        w,
        h,
        Some(Color::rgba(theme.panel, theme.panel_alpha as f32)),
        Some(Stroke::new(theme.grid, 1.0)),
    );
    let (bx, by) = (x + 10.0, y - 9.0);
    let half = len / 2.0;
    fig.rect(bx, by - 5.0, half, 5.0, Some(theme.text.into()), None);
    fig.rect(
        bx + half,
        by - 5.0,
        len - half,
        5.0,
        Some(theme.panel.into()),
        None,
    );
    fig.rect(
        bx,
        by - 5.0,
        len,
        5.0,
        None,
        Some(Stroke::new(theme.text, 1.0)),
    );
    for (px, s) in [(bx, "0".to_string()), (bx + len, label)] {
        fig.text(
            Text::new(s, px, by - 8.0, ts, theme.text).anchored(Anchor::Middle, VAlign::Bottom),
        );
    }
}

/// Appends a north arrow centred at `(cx, cy)`, `size` pixels tall, pointing `angle` radians
/// clockwise from the picture's up (the grid convergence on a projected map).
pub fn north_arrow(fig: &mut Figure, cx: f32, cy: f32, size: f32, angle: f32, theme: &Theme) {
    fig.circle(
        cx,
        cy,
        size * 0.62,
        Some(Color::rgba(theme.panel, theme.panel_alpha as f32)),
        Some(Stroke::new(theme.grid, 1.0)),
    );
    let rot = |u: f32, v: f32| -> (f32, f32) {
        let (s, c) = angle.sin_cos();
        (cx + u * c - v * s, cy + u * s + v * c)
    };
    let h = size * 0.42;
    let w = size * 0.22;
    let tip = rot(0.0, -h);
    let notch = rot(0.0, h * 0.45);
    fig.polygon(vec![tip, rot(-w, h), notch], Some(theme.text.into()), None);
    fig.polygon(
        vec![tip, rot(w, h), notch],
        Some(Color::rgba(theme.muted_text, 0.45)),
        Some(Stroke::new(theme.text, 0.8)),
    );
    let (lx, ly) = rot(0.0, -h - 2.0);
    fig.text(
        Text::new("N", lx, ly, theme.label_size as f32, theme.text)
            .anchored(Anchor::Middle, VAlign::Bottom)
            .bold(),
    );
}

/// Legend rows for `routes` in the theme's palette.
pub fn route_items(routes: &[(&str, &crate::plan::Route)], theme: &Theme) -> Vec<LegendItem> {
    routes
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            LegendItem::line(
                *name,
                theme.route_color(i),
                theme.route_width_px as f32,
                None,
            )
        })
        .collect()
}

/// Legend rows for start and goal.
pub fn endpoint_items(theme: &Theme) -> [LegendItem; 2] {
    [
        LegendItem::new(
            "Start",
            Symbol::Marker {
                shape: MarkerShape::Circle,
                fill: theme.start,
                outline: theme.text,
            },
        ),
        LegendItem::new(
            "Goal",
            Symbol::Marker {
                shape: MarkerShape::Star,
                fill: theme.goal,
                outline: theme.text,
            },
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice() {
        assert_eq!(nice_step(1000.0, 5), 200.0);
        assert_eq!(nice_step(7.0, 5), 2.0);
        assert_eq!(
            nice_ticks(312.0, 1478.0, 6),
            vec![400.0, 600.0, 800.0, 1000.0, 1200.0, 1400.0]
        );
        assert_eq!(nice_ticks(0.0, 1.0, 4), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert!(nice_ticks(2.0, 1.0, 4).is_empty());
        assert_eq!(format_number(1200.0, 200.0), "1200");
        assert_eq!(format_number(0.25, 0.25), "0.25");
        assert_eq!(format_number(-0.0, 1.0), "0");
    }

    #[test]
    fn scale_bars_are_round() {
        assert_eq!(scale_bar_length_m(7300.0), 5000.0);
        assert_eq!(scale_bar_length_m(1900.0), 1000.0);
        assert_eq!(scale_bar_length_m(2100.0), 2000.0);
        assert_eq!(distance_label(2000.0), "2 km");
        assert_eq!(distance_label(2500.0), "2.5 km");
        assert_eq!(distance_label(500.0), "500 m");
    }

    #[test]
    fn legend_texts_lie_inside_its_box() {
        let theme = Theme::default();
        let items = vec![
            LegendItem::line("hybrid-astar", [0, 0, 255], 3.0, None),
            LegendItem::patch("Valley lines", Color::rgba([255, 0, 0], 0.4), None),
        ];
        let mut f = Figure::new(400, 200, [0, 0, 0]);
        let (w, h) = legend(&mut f, 10.0, 10.0, &items, Some("Routes"), &theme);
        assert_eq!((w, h), legend_size(&items, Some("Routes"), &theme));
        let texts = f.texts();
        assert_eq!(texts.len(), 3);
        for t in texts {
            let (x0, y0, x1, y1) = t.extent();
            assert!(
                x0 >= 10.0 && y0 >= 10.0 && x1 <= 10.0 + w && y1 <= 10.0 + h,
                "{}: {:?}",
                t.text,
                t.extent()
            );
        }
    }
}
