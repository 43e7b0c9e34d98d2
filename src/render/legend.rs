//! Picture furniture shared by all pictures: titles, legends, colour bars, scale bars, a north
//! arrow and "nice" axis ticks.
//!
//! Ticks follow the usual 1-2-5 rule: the step is the smallest of {1, 2, 2.5, 5, 10} x 10^k
//! giving at most the requested number of intervals. Scale bars use 1-2-5 lengths in metres or
//! kilometres.

use super::draw::{self, MarkerShape, Stroke};
use super::image::{Image, Rgb};
use super::style::Theme;
use super::text::{self, Anchor, TextStyle};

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

/// A legend entry's symbol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Symbol {
    /// A line sample.
    Line {
        /// Colour.
        color: Rgb,
        /// Width in pixels.
        width_px: f64,
        /// Optional dash pattern `(on, off)` in pixels.
        dash: Option<(f64, f64)>,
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
        /// Fill colour.
        color: Rgb,
        /// Fill opacity.
        alpha: f64,
    },
    /// A few scattered dots (point clouds such as valley points).
    Dots(Rgb),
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
}

const SYMBOL_W: f64 = 34.0;
const PAD: f64 = 10.0;

fn row_height(theme: &Theme) -> f64 {
    text::text_height(theme.label_scale).max(14.0) + 8.0
}

/// Size `(width, height)` in pixels of the legend box for `items`, with an optional heading.
pub fn legend_size(items: &[LegendItem], heading: Option<&str>, theme: &Theme) -> (usize, usize) {
    let mut w = items
        .iter()
        .map(|i| text::text_width(&i.label, theme.label_scale))
        .fold(0.0, f64::max)
        + SYMBOL_W
        + 8.0;
    let mut h = items.len() as f64 * row_height(theme);
    if let Some(t) = heading {
        w = w.max(text::text_width(t, theme.label_scale));
        h += row_height(theme);
    }
    (
        (w + 2.0 * PAD).ceil() as usize,
        (h + 2.0 * PAD - 4.0).ceil() as usize,
    )
}

/// Draws a legend box with its top-left corner at `(x, y)`; returns its size.
pub fn draw_legend(
    img: &mut Image,
    x: f64,
    y: f64,
    items: &[LegendItem],
    heading: Option<&str>,
    theme: &Theme,
) -> (usize, usize) {
    let (w, h) = legend_size(items, heading, theme);
    let (xi, yi) = (x.round() as i64, y.round() as i64);
    draw::fill_rect(
        img,
        xi,
        yi,
        w as i64,
        h as i64,
        theme.panel,
        theme.panel_alpha,
    );
    draw::rect_outline(img, xi, yi, w as i64, h as i64, theme.grid);
    let rh = row_height(theme);
    let mut cy = y + PAD + rh / 2.0 - 4.0;
    let label = TextStyle::new(theme.label_scale, theme.text);
    if let Some(t) = heading {
        text::draw_text(img, x + PAD, cy, t, &label, Anchor::MiddleLeft);
        cy += rh;
    }
    for item in items {
        let sx = x + PAD;
        match item.symbol {
            Symbol::Line {
                color,
                width_px,
                dash,
            } => {
                let mut s = Stroke::solid(theme.route_halo, width_px + 2.0);
                draw::line(img, (sx, cy), (sx + SYMBOL_W - 6.0, cy), &s);
                s = Stroke::solid(color, width_px);
                if let Some((on, off)) = dash {
                    s = s.dashed(on, off);
                }
                draw::line(img, (sx, cy), (sx + SYMBOL_W - 6.0, cy), &s);
            }
            Symbol::Marker {
                shape,
                fill,
                outline,
            } => draw::marker(
                img,
                shape,
                sx + (SYMBOL_W - 6.0) / 2.0,
                cy,
                6.5,
                fill,
                outline,
            ),
            Symbol::Patch { color, alpha } => {
                let (px, py) = (sx.round() as i64, (cy - 6.0).round() as i64);
                draw::fill_rect(img, px, py, (SYMBOL_W - 6.0) as i64, 12, color, alpha);
                draw::rect_outline(img, px, py, (SYMBOL_W - 6.0) as i64, 12, theme.frame);
            }
            Symbol::Dots(color) => {
                for (dx, dy) in [
                    (3.0, -3.0),
                    (9.0, 3.0),
                    (15.0, -1.0),
                    (21.0, 4.0),
                    (25.0, -4.0),
                ] {
                    draw::fill_circle(img, sx + dx, cy + dy, 1.8, color, 1.0);
                }
            }
        }
        text::draw_text(
            img,
            sx + SYMBOL_W,
            cy,
            &item.label,
            &label,
            Anchor::MiddleLeft,
        );
        cy += rh;
    }
    (w, h)
}

/// Height of the title block drawn by [`draw_title`].
pub fn title_height(theme: &Theme, subtitle: bool) -> usize {
    let mut h = theme.margin_px as f64 * 0.75 + text::text_height(theme.title_scale) + 10.0;
    if subtitle {
        h += text::text_height(theme.tick_scale) + 8.0;
    }
    h.ceil() as usize
}

/// Draws the title (and an optional subtitle) at the top left; returns the block height.
pub fn draw_title(img: &mut Image, title: &str, subtitle: Option<&str>, theme: &Theme) -> usize {
    let x = theme.margin_px as f64;
    let mut y = theme.margin_px as f64 * 0.75;
    text::draw_text(
        img,
        x,
        y,
        title,
        &TextStyle::new(theme.title_scale, theme.text),
        Anchor::TopLeft,
    );
    y += text::text_height(theme.title_scale) + 8.0;
    if let Some(s) = subtitle {
        text::draw_text(
            img,
            x,
            y,
            s,
            &TextStyle::new(theme.tick_scale, theme.muted_text),
            Anchor::TopLeft,
        );
    }
    title_height(theme, subtitle.is_some())
}

/// Width in pixels of a vertical colour bar of bar width `bar_w` with tick labels for
/// `[lo, hi]` and a heading.
pub fn colorbar_width(lo: f64, hi: f64, bar_w: usize, heading: &str, theme: &Theme) -> usize {
    let step = nice_step(hi - lo, 6);
    let lab = nice_ticks(lo, hi, 6)
        .iter()
        .map(|v| text::text_width(&format!("{} m", format_number(*v, step)), theme.tick_scale))
        .fold(0.0, f64::max);
    let head = text::text_width(heading, theme.label_scale);
    ((bar_w as f64 + 8.0 + lab).max(head)).ceil() as usize
}

/// Draws a vertical elevation colour bar: heading at `(x, y)`, then a `bar_w` x `bar_h` bar
/// (high values at the top) with tick labels in metres on its right.
#[allow(clippy::too_many_arguments)]
pub fn draw_colorbar(
    img: &mut Image,
    x: f64,
    y: f64,
    bar_w: usize,
    bar_h: usize,
    lo: f64,
    hi: f64,
    heading: &str,
    theme: &Theme,
) {
    text::draw_text(
        img,
        x,
        y,
        heading,
        &TextStyle::new(theme.label_scale, theme.text),
        Anchor::TopLeft,
    );
    let top = (y + text::text_height(theme.label_scale) + 10.0).round() as i64;
    let xi = x.round() as i64;
    let hh = bar_h.max(2) as i64;
    for j in 0..hh {
        let t = 1.0 - j as f64 / (hh - 1) as f64;
        draw::fill_rect(img, xi, top + j, bar_w as i64, 1, theme.ramp.at(t), 1.0);
    }
    draw::rect_outline(img, xi - 1, top - 1, bar_w as i64 + 2, hh + 2, theme.frame);
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        return;
    }
    let step = nice_step(hi - lo, 6);
    let ts = TextStyle::new(theme.tick_scale, theme.muted_text);
    for v in nice_ticks(lo, hi, 6) {
        let ty = top as f64 + (hi - v) / (hi - lo) * (hh - 1) as f64 + 0.5;
        let x1 = (xi + bar_w as i64) as f64;
        draw::line(
            img,
            (x1 - 4.0, ty),
            (x1 + 4.0, ty),
            &Stroke::solid(theme.frame, 1.0),
        );
        text::draw_text(
            img,
            x1 + 8.0,
            ty,
            &format!("{} m", format_number(v, step)),
            &ts,
            Anchor::MiddleLeft,
        );
    }
}

/// A scale-bar length (1-2-5 x 10^k metres) no longer than `max_m`.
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

/// `m` metres as a short label ("500 m", "2 km", "2.5 km").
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

/// Draws a two-segment black/white scale bar on a panel with its bottom-left corner at `(x, y)`,
/// at most `max_px` long for `px_per_m` pixels per metre. Returns the panel size.
pub fn draw_scale_bar(
    img: &mut Image,
    x: f64,
    y: f64,
    px_per_m: f64,
    max_px: f64,
    theme: &Theme,
) -> (usize, usize) {
    let len_m = scale_bar_length_m(max_px / px_per_m);
    if len_m <= 0.0 {
        return (0, 0);
    }
    let len_px = len_m * px_per_m;
    let ts = TextStyle::new(theme.tick_scale, theme.text);
    let th = text::text_height(theme.tick_scale);
    let label = distance_label(len_m);
    let lw = text::text_width(&label, theme.tick_scale);
    let w = len_px + lw / 2.0 + 24.0;
    let h = th + 30.0;
    let (px, py) = (x.round() as i64, (y - h).round() as i64);
    draw::fill_rect(
        img,
        px,
        py,
        w.ceil() as i64,
        h.ceil() as i64,
        theme.panel,
        theme.panel_alpha,
    );
    draw::rect_outline(img, px, py, w.ceil() as i64, h.ceil() as i64, theme.grid);
    let bx = x + 10.0;
    let by = y - 12.0;
    let half = len_px / 2.0;
    draw::fill_rect(
        img,
        bx.round() as i64,
        (by - 6.0) as i64,
        half.round() as i64,
        6,
        theme.text,
        1.0,
    );
    draw::fill_rect(
        img,
        (bx + half).round() as i64,
        (by - 6.0) as i64,
        (len_px - half).round() as i64,
        6,
        theme.panel,
        1.0,
    );
    draw::rect_outline(
        img,
        bx.round() as i64,
        (by - 6.0) as i64,
        len_px.round() as i64 + 1,
        6,
        theme.text,
    );
    text::draw_text(img, bx, by - 10.0, "0", &ts, Anchor::BottomCenter);
    text::draw_text(
        img,
        bx + len_px,
        by - 10.0,
        &label,
        &ts,
        Anchor::BottomCenter,
    );
    (w.ceil() as usize, h.ceil() as usize)
}

/// Draws a north arrow centred at `(cx, cy)` of height `size` pixels.
pub fn draw_north_arrow(img: &mut Image, cx: f64, cy: f64, size: f64, theme: &Theme) {
    let h = size / 2.0;
    let w = size * 0.28;
    let tip = (cx, cy - h + 10.0);
    let base = cy + h;
    draw::fill_circle(
        img,
        cx,
        cy + 4.0,
        size * 0.62,
        theme.panel,
        theme.panel_alpha,
    );
    draw::fill_polygon(
        img,
        &[tip, (cx - w, base), (cx, base - size * 0.22)],
        theme.text,
        1.0,
    );
    draw::fill_polygon(
        img,
        &[tip, (cx + w, base), (cx, base - size * 0.22)],
        theme.muted_text,
        0.55,
    );
    text::draw_text(
        img,
        cx,
        cy - h + 6.0,
        "N",
        &TextStyle::new(theme.label_scale, theme.text),
        Anchor::BottomCenter,
    );
}

/// One legend line per route, in the planner palette's order.
pub fn route_items(routes: &[(&str, &crate::plan::Route)], theme: &Theme) -> Vec<LegendItem> {
    routes
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            LegendItem::new(
                *name,
                Symbol::Line {
                    color: theme.route_color(i),
                    width_px: theme.route_width_px,
                    dash: None,
                },
            )
        })
        .collect()
}

/// The start and goal markers' legend entries.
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
        assert_eq!(format_number(0.5, 0.5), "0.5");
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
    fn legend_draws_inside_its_box() {
        let theme = Theme::default();
        let items = vec![
            LegendItem::new(
                "hybrid-astar",
                Symbol::Line {
                    color: [0, 0, 255],
                    width_px: 3.0,
                    dash: None,
                },
            ),
            LegendItem::new("valley points", Symbol::Dots([255, 0, 0])),
        ];
        let mut img = Image::new(400, 200, [0, 0, 0]);
        let (w, h) = draw_legend(&mut img, 10.0, 10.0, &items, Some("Routes"), &theme);
        assert_eq!((w, h), legend_size(&items, Some("Routes"), &theme));
        assert!(img.get(12, 12).unwrap()[0] > 200);
        assert_eq!(img.get(10 + w + 5, 10 + h / 2), Some([0, 0, 0]));
        assert!(img.pixels().contains(&[0, 0, 255]));
    }
}
