//! The learning-curve plot: the per-episode training return and its trailing moving average,
//! over 201 episodes `[i−200, i]` (fewer at the start; SPEC §8) or, for a short run, over a
//! tenth of it.

use crate::chart::{Chart, Series};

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

/// The smoothing window of a learning curve of `n` episodes: the paper's [`WINDOW`] once the run
/// is ten times as long, else a tenth of the run (at least 1). A 200-episode quickstart smoothed
/// over 201 episodes is a nearly flat line, whatever the run learnt.
pub fn smoothing_window(n: usize) -> usize {
    WINDOW.min((n / 10).max(1))
}

/// An SVG document plotting `returns` (grey) and their trailing mean (blue) over
/// [`smoothing_window`] episodes, with round ticks ([`crate::chart`]).
pub fn learning_curve_svg(title: &str, returns: &[f64]) -> String {
    let window = smoothing_window(returns.len());
    let points = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect()
    };
    let series = |label: String, color, values: &[f64]| Series {
        label,
        color,
        points: points(values),
        band: None,
        right_axis: false,
        dashed: false,
    };
    Chart {
        title: title.to_string(),
        x_label: "training episode".into(),
        y_label: "episode return".into(),
        y2_label: None,
        y2_range: None,
        series: vec![
            series("return of each training episode".into(), "#bbbbbb", returns),
            series(
                format!("trailing mean over {window} episodes"),
                "#1f5fbf",
                &trailing_mean(returns, window),
            ),
        ],
        notes: Vec::new(),
    }
    .to_svg()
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
        let names = firmware_sim::svg::element_names(&svg).unwrap();
        assert_eq!(
            (names[0].as_str(), svg.matches("<polyline").count()),
            ("svg", 2)
        );
        assert!(svg.contains("a &lt;b&gt;"));
    }

    #[test]
    fn the_window_fits_the_run() {
        assert_eq!(smoothing_window(200), 20);
        assert_eq!(smoothing_window(5002), WINDOW);
        assert_eq!(smoothing_window(3), 1);
        assert_eq!(smoothing_window(0), 1);
    }
}
