//! A small hand-written SVG line chart: series with optional shaded bands, axes with round
//! ticks, a legend, and an optional second y axis (for Fig. 5's R² next to the return). Every
//! chart the trainer writes goes through it: the learning curve (`plot`), Fig. 3 and Fig. 5
//! (`experiments::report`, `model_report`).
//!
//! Two rules keep a chart truthful:
//! - a value that is not finite leaves a gap in its line; no coordinate is ever NaN (an SVG
//!   renderer drops a whole polyline with one NaN point);
//! - on an axis with a fixed range, a value outside the range is drawn on the range's edge as
//!   a triangle pointing the way it lies, and a note under the chart counts them.
//!
//! No plotting dependency: the output is a few hundred lines of plain SVG that any browser shows.

use firmware_sim::svg::{points, Document};
use std::fmt::Write as _;

/// One line, optionally with a shaded band around it.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// CSS colour.
    pub color: &'static str,
    /// Points `(x, y)`.
    pub points: Vec<(f64, f64)>,
    /// The band's lower and upper edge at each point (same length as `points`), if any; it
    /// need not be symmetric (a bootstrap interval is not).
    pub band: Option<Vec<(f64, f64)>>,
    /// Draw on the right-hand axis instead of the left one.
    pub right_axis: bool,
    /// Dashed line (to tell the right-axis series apart).
    pub dashed: bool,
}

/// A chart: title, axis labels and series.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the left y axis.
    pub y_label: String,
    /// Label of the right y axis, if any series uses it.
    pub y2_label: Option<String>,
    /// Fixed range for the right axis (e.g. R² in [0, 1]); derived from data when `None`.
    pub y2_range: Option<(f64, f64)>,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Lines of text drawn under the plot (caveats such as "1 seed: no band").
    pub notes: Vec<String>,
}

const WIDTH: f64 = 720.0;
const HEIGHT: f64 = 460.0;
const LEFT: f64 = 75.0;
const RIGHT: f64 = 75.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 60.0;
const NOTE_LINE: f64 = 15.0;
const LEGEND_LINE: f64 = 16.0;

impl Chart {
    /// Renders the chart as a complete SVG document.
    pub fn to_svg(&self) -> String {
        let mut notes = self.notes.clone();
        if let Some((lo, hi)) = self.y2_range {
            let outside = self
                .series
                .iter()
                .filter(|s| s.right_axis)
                .flat_map(|s| &s.points)
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (*y < lo || *y > hi))
                .count();
            if outside > 0 {
                notes.push(format!(
                    "{outside} point(s) outside the right axis's range {} to {} are drawn on its edge as triangles.",
                    fmt_tick(lo),
                    fmt_tick(hi)
                ));
            }
        }
        // Legend and notes go under the plot, one line each, so they never hide a curve.
        let legend_top = HEIGHT - 8.0;
        let notes_top = legend_top + LEGEND_LINE * self.series.len() as f64 + 4.0;
        let height = notes_top + NOTE_LINE * notes.len() as f64;
        let plot_w = WIDTH - LEFT - RIGHT;
        let plot_h = HEIGHT - TOP - BOTTOM;
        let (x_min, x_max) = padded_range(self.series.iter().flat_map(xs), false);
        // Episode axes start at 0 even when the first point is episode 1.
        let x_min = if x_min > 0.0 { 0.0 } else { x_min };
        let (y_min, y_max) = padded_range(
            self.series
                .iter()
                .filter(|s| !s.right_axis)
                .flat_map(band_extent),
            true,
        );
        let (y2_min, y2_max) = self.y2_range.unwrap_or_else(|| {
            padded_range(
                self.series
                    .iter()
                    .filter(|s| s.right_axis)
                    .flat_map(band_extent),
                true,
            )
        });
        let sx = |x: f64| LEFT + (x - x_min) / (x_max - x_min) * plot_w;
        let sy = |y: f64| TOP + (1.0 - (y - y_min) / (y_max - y_min)) * plot_h;
        let sy2 = |y: f64| TOP + (1.0 - (y - y2_min) / (y2_max - y2_min)) * plot_h;

        let mut s = Document::new(
            WIDTH,
            height,
            r#"font-family="sans-serif" font-size="12""#,
            false,
        );
        s.line(format_args!(
            r#"<rect width="100%" height="100%" fill="white"/>"#
        ));
        s.line(format_args!(
            r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
            WIDTH / 2.0,
            escape(&self.title)
        ));
        // Grid and ticks.
        for t in ticks(x_min, x_max) {
            let x = sx(t);
            s.line(format_args!(
                r##"<line x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{:.1}" stroke="#e4e4e4"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                TOP + plot_h,
                TOP + plot_h + 16.0,
                fmt_tick(t)
            ));
        }
        for t in ticks(y_min, y_max) {
            let y = sy(t);
            s.line(format_args!(
                r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                LEFT + plot_w,
                LEFT - 6.0,
                y + 4.0,
                fmt_tick(t)
            ));
        }
        let has_right = self.series.iter().any(|s| s.right_axis);
        if has_right {
            for t in ticks(y2_min, y2_max) {
                s.line(format_args!(
                    r#"<text x="{:.1}" y="{:.1}" text-anchor="start">{}</text>"#,
                    LEFT + plot_w + 6.0,
                    sy2(t) + 4.0,
                    fmt_tick(t)
                ));
            }
        }
        s.line(format_args!(
            r#"<rect x="{LEFT}" y="{TOP}" width="{plot_w}" height="{plot_h}" fill="none" stroke="black"/>"#
        ));
        // Axis labels.
        s.line(format_args!(
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            LEFT + plot_w / 2.0,
            TOP + plot_h + 40.0,
            escape(&self.x_label)
        ));
        s.line(format_args!(
            r#"<text transform="translate(18 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
            TOP + plot_h / 2.0,
            escape(&self.y_label)
        ));
        if let (true, Some(label)) = (has_right, &self.y2_label) {
            s.line(format_args!(
                r#"<text transform="translate({:.1} {:.1}) rotate(90)" text-anchor="middle">{}</text>"#,
                WIDTH - 18.0,
                TOP + plot_h / 2.0,
                escape(label)
            ));
        }
        // On a fixed range a value is drawn on the edge it lies beyond.
        let (y_lo, y_hi) = (y_min, y_max);
        let range_of = |series: &Series| {
            if series.right_axis {
                (y2_min, y2_max)
            } else {
                (y_lo, y_hi)
            }
        };
        // Bands first so that every line is drawn over every band; a band is cut where a
        // value or an edge is not finite.
        for series in &self.series {
            let scale_y = |y: f64| if series.right_axis { sy2(y) } else { sy(y) };
            let (lo, hi) = range_of(series);
            if let Some(band) = &series.band {
                let banded: Vec<(f64, f64, f64, f64)> = series
                    .points
                    .iter()
                    .zip(band)
                    .map(|(&(x, y), &(lower, upper))| (x, y, lower, upper))
                    .collect();
                let finite = |p: &(f64, f64, f64, f64)| {
                    p.0.is_finite() && p.1.is_finite() && p.2.is_finite() && p.3.is_finite()
                };
                for run in banded.split(|p| !finite(p)) {
                    if run.is_empty() {
                        continue;
                    }
                    let mut d = String::new();
                    for (i, (x, _, _, upper)) in run.iter().enumerate() {
                        let _ = write!(
                            d,
                            "{}{:.2},{:.2} ",
                            if i == 0 { "M" } else { "L" },
                            sx(*x),
                            scale_y(upper.clamp(lo, hi))
                        );
                    }
                    for (x, _, lower, _) in run.iter().rev() {
                        let _ = write!(d, "L{:.2},{:.2} ", sx(*x), scale_y(lower.clamp(lo, hi)));
                    }
                    s.line(format_args!(
                        r#"<path d="{}Z" fill="{}" fill-opacity="0.2" stroke="none"/>"#,
                        d, series.color
                    ));
                }
            }
        }
        for series in &self.series {
            let scale_y = |y: f64| if series.right_axis { sy2(y) } else { sy(y) };
            let (lo, hi) = range_of(series);
            let dash = if series.dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            };
            // A gap wherever a coordinate is not finite.
            for run in series
                .points
                .split(|(x, y)| !(x.is_finite() && y.is_finite()))
                .filter(|run| !run.is_empty())
            {
                if let [(x, y)] = run {
                    s.line(format_args!(
                        r#"<circle cx="{:.2}" cy="{:.2}" r="3" fill="{}"/>"#,
                        sx(*x),
                        scale_y(y.clamp(lo, hi)),
                        series.color
                    ));
                    continue;
                }
                let pts = points(run.iter().map(|(x, y)| (sx(*x), scale_y(y.clamp(lo, hi)))));
                s.line(format_args!(
                    r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.6"{dash}/>"#,
                    pts, series.color
                ));
            }
            // Values beyond the range: a triangle on the edge, pointing the way they lie.
            for &(x, y) in series
                .points
                .iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
            {
                if y < lo || y > hi {
                    let (cx, cy) = (sx(x), scale_y(y.clamp(lo, hi)));
                    let tip = if y < lo { cy + 6.0 } else { cy - 6.0 };
                    s.line(format_args!(
                        r#"<path d="M{:.2},{cy:.2} L{:.2},{cy:.2} L{cx:.2},{tip:.2} Z" fill="{}"/>"#,
                        cx - 5.0,
                        cx + 5.0,
                        series.color
                    ));
                }
            }
        }
        for (i, series) in self.series.iter().enumerate() {
            let y = legend_top + LEGEND_LINE * i as f64;
            let dash = if series.dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            };
            s.line(format_args!(
                r#"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{}" stroke-width="3"{dash}/><text x="{:.1}" y="{:.1}">{}</text>"#,
                LEFT,
                LEFT + 24.0,
                series.color,
                LEFT + 30.0,
                y + 4.0,
                escape(&series.label)
            ));
        }
        for (i, note) in notes.iter().enumerate() {
            s.line(format_args!(
                r#"<text x="{LEFT}" y="{:.1}" font-size="11" fill="gray">{}</text>"#,
                notes_top + 4.0 + NOTE_LINE * i as f64,
                escape(note)
            ));
        }
        s.finish()
    }
}

fn xs(s: &Series) -> impl Iterator<Item = f64> + '_ {
    s.points.iter().map(|p| p.0)
}

/// Every y value a series occupies, band edges included.
fn band_extent(s: &Series) -> Vec<f64> {
    match &s.band {
        Some(b) => s
            .points
            .iter()
            .zip(b)
            .flat_map(|(&(_, y), &(lo, hi))| [y, lo, hi])
            .collect(),
        None => s.points.iter().map(|p| p.1).collect(),
    }
}

/// The data range, widened a little for y (so lines do not touch the frame) and never empty.
fn padded_range(values: impl Iterator<Item = f64>, pad: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let half = if lo.abs() > 1e-12 {
            lo.abs() * 0.05
        } else {
            0.5
        };
        return (lo - half, hi + half);
    }
    if pad {
        let p = (hi - lo) * 0.05;
        (lo - p, hi + p)
    } else {
        (lo, hi)
    }
}

/// About five round tick values (1, 2 or 5 times a power of ten apart) inside `[lo, hi]`.
pub fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if span <= 0.0 || !span.is_finite() {
        return vec![lo];
    }
    let raw = span / 5.0;
    let magnitude = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * magnitude);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + step * 1e-9 {
        // Snap to the step grid so that 0.30000000000000004 prints as 0.3.
        out.push((t / step).round() * step);
        t += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    if v.abs() >= 1000.0 || v == v.trunc() {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

/// Escapes text for use inside SVG/XML (the workspace's one escape, in [`firmware_sim::svg`]).
pub use firmware_sim::svg::escape;
