//! The learning-curve plot: a hand-written SVG of the per-episode training return and its
//! trailing moving average over 201 episodes `[i−200, i]` (fewer at the start; SPEC §8).

use std::fmt::Write;

/// The SPEC §8 window.
pub const WINDOW: usize = 201;

/// Trailing moving average: `out[i] = mean(xs[max(0, i+1−window)..=i])` (a window of 0 counts
/// as 1). Each window is summed afresh: O(n·w), about 10^6 additions for a 5000-episode run, and
/// free of the drift of a running sum that adds and subtracts. The one definition in the crate:
/// `experiments::aggregate` validates its input and calls this.
pub fn trailing_mean(xs: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    (0..xs.len())
        .map(|i| {
            let slice = &xs[(i + 1).saturating_sub(window)..=i];
            slice.iter().sum::<f64>() / slice.len() as f64
        })
        .collect()
}

/// An SVG document plotting `returns` (thin grey) and their moving average (blue).
pub fn learning_curve_svg(title: &str, returns: &[f64]) -> String {
    let (w, h, ml, mr, mt, mb) = (800.0, 450.0, 70.0, 20.0, 40.0, 50.0);
    let ma = trailing_mean(returns, WINDOW);
    let finite = returns.iter().copied().filter(|v| v.is_finite());
    let (mut lo, mut hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    let n = returns.len().max(2) as f64;
    let x = |i: usize| ml + (w - ml - mr) * i as f64 / (n - 1.0);
    let y = |v: f64| mt + (h - mt - mb) * (1.0 - (v - lo) / (hi - lo));
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = write!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
        w / 2.0,
        escape(title)
    );
    // Axes with five ticks each.
    let _ = write!(
        s,
        r#"<path d="M{ml} {mt} V{} H{}" stroke="black" fill="none"/>"#,
        h - mb,
        w - mr
    );
    for t in 0..=4 {
        let v = lo + (hi - lo) * t as f64 / 4.0;
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{v:.1}</text>"#,
            ml - 6.0,
            y(v) + 4.0
        );
        let i = ((returns.len().max(1) - 1) as f64 * t as f64 / 4.0).round() as usize;
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{i}</text>"#,
            x(i),
            h - mb + 18.0
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">training episode</text>"#,
        (ml + w - mr) / 2.0,
        h - 10.0
    );
    let _ = write!(
        s,
        r#"<text transform="translate(16 {}) rotate(-90)" text-anchor="middle">episode return (moving average of {WINDOW})</text>"#,
        (mt + h - mb) / 2.0
    );
    for (series, style) in [
        (returns, r##"stroke="#bbbbbb" stroke-width="0.6""##),
        (&ma[..], r##"stroke="#1f5fbf" stroke-width="2""##),
    ] {
        if series.is_empty() {
            continue;
        }
        let mut d = String::new();
        for (i, &v) in series.iter().enumerate() {
            if v.is_finite() {
                let _ = write!(
                    d,
                    "{}{:.2} {:.2}",
                    if d.is_empty() { "M" } else { " L" },
                    x(i),
                    y(v)
                );
            }
        }
        let _ = write!(s, r#"<path d="{d}" fill="none" {style}/>"#);
    }
    s.push_str("</svg>\n");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trailing_mean_uses_fewer_at_the_start() {
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(trailing_mean(&xs, 3), vec![1.0, 1.5, 2.0, 3.0, 4.0]);
        let long: Vec<f64> = (0..300).map(|i| i as f64).collect();
        let ma = trailing_mean(&long, WINDOW);
        // At i = 250 the window is 50..=250, mean 150.
        assert!((ma[250] - 150.0).abs() < 1e-9);
    }

    #[test]
    fn svg_is_well_formed_and_has_both_series() {
        let svg = learning_curve_svg("a <b>", &[1.0, 3.0, 2.0]);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<path d=\"M").count(), 3); // axes + two series
        assert!(svg.contains("a &lt;b&gt;"));
    }
}
