//! Every chart the trainer writes, rendered to pixels: each series it lists must show up in its
//! own colour. A chart can be valid XML and still draw nothing (a polyline with one `NaN`
//! coordinate is dropped whole by a renderer), so the check is on the rendered image.

use host_trainer::chart::Chart;
use host_trainer::lab::experiments::{report, rundir};
use std::path::Path;

/// Renders `svg` and counts, for each colour, the pixels within 40 of it on every channel.
fn pixels_of(svg: &str, colours: &[&str]) -> Vec<usize> {
    let tree = resvg::usvg::Tree::from_str(svg, &resvg::usvg::Options::default()).unwrap();
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    let rgb = |hex: &str| {
        let v = u32::from_str_radix(hex.trim_start_matches('#'), 16).unwrap();
        [
            (v >> 16) as i32 & 255,
            (v >> 8) as i32 & 255,
            v as i32 & 255,
        ]
    };
    colours
        .iter()
        .map(|c| {
            let want = rgb(c);
            pixmap
                .pixels()
                .iter()
                .filter(|p| {
                    let got = [p.red() as i32, p.green() as i32, p.blue() as i32];
                    p.alpha() > 200 && got.iter().zip(&want).all(|(a, b)| (a - b).abs() <= 40)
                })
                .count()
        })
        .collect()
}

/// Every series of `chart` is drawn: at least `min` pixels of its colour, no NaN coordinate.
fn assert_every_series_drawn(chart: &Chart, what: &str, min: usize) {
    let svg = chart.to_svg();
    assert!(!svg.contains("NaN"), "{what}: a NaN coordinate");
    let colours: Vec<&str> = chart.series.iter().map(|s| s.color).collect();
    for (series, n) in chart.series.iter().zip(pixels_of(&svg, &colours)) {
        assert!(
            n >= min,
            "{what}: series {:?} has {n} pixels of {}",
            series.label,
            series.color
        );
    }
}

/// The quickstart's learning curve: a 200-episode run that learns. Both series are drawn, the
/// trailing mean over 20 episodes (not 201) rises from start to end, and the y ticks are round.
#[test]
fn learning_curve_of_a_short_run() {
    let returns: Vec<f64> = (0..200)
        .map(|i| -226.0 + 28.0 * i as f64 / 199.0 + 6.0 * ((i * 37 % 11) as f64 - 5.0))
        .collect();
    let svg = host_trainer::run::plot::learning_curve_svg("quickstart", &returns);
    assert!(!svg.contains("NaN"));
    let n = pixels_of(&svg, &["#bbbbbb", "#1f5fbf"]);
    assert!(n[0] > 200 && n[1] > 200, "{n:?}");
    assert!(svg.contains("trailing mean over 20 episodes"));
    // The mean's polyline: its last point is higher on the page (smaller y) than its first.
    let line = svg
        .lines()
        .filter(|l| l.contains("<polyline"))
        .nth(1)
        .unwrap();
    let pts: Vec<f64> = line
        .split("points=\"")
        .nth(1)
        .unwrap()
        .split('"')
        .next()
        .unwrap()
        .split(' ')
        .map(|p| p.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(
        pts.last().unwrap() < &(pts[0] - 40.0),
        "{} -> {}",
        pts[0],
        pts.last().unwrap()
    );
    // Left-axis tick labels are whole multiples of one round step (1, 2 or 5 × 10^k).
    let ticks: Vec<f64> = svg
        .lines()
        .filter(|l| l.contains(r#"text-anchor="end""#))
        .filter_map(|l| l.split('>').nth(2)?.split('<').next()?.parse().ok())
        .collect();
    assert!(ticks.len() >= 3, "{ticks:?}");
    let step = ticks[1] - ticks[0];
    let mantissa = step.abs() / 10f64.powf(step.abs().log10().floor());
    assert!(
        [1.0, 2.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-9),
        "step {step}"
    );
    assert!(
        ticks.iter().all(|t| (t / step).fract().abs() < 1e-9),
        "{ticks:?}"
    );
}

/// Fig. 3 and Fig. 5 of the committed one-seed runs (the six run directories that
/// `results/paper-1seed-1250` reports), as `report` draws them: every series is drawn, including predator-prey's reward R², whose checkpoint 0
/// has none (a gap, not a lost line), and navigation's untrained R² of about −18 sits on the
/// 0…1 axis's edge as a marked point.
#[test]
fn report_figures_draw_every_series() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../results");
    let dirs = rundir::expand_run_dirs(&[
        results.join("paper-1seed-1250"),
        results.join("masac-g1-seed1/spread"),
        results.join("masac-g1-seed1/tag"),
        results.join("tag-seed1-comparison/mambpo"),
        results.join("tag-seed1-comparison/masac-g10"),
    ])
    .unwrap();
    assert_eq!(dirs.len(), 6, "{dirs:?}");
    let runs = dirs.iter().map(|d| rundir::load(d).unwrap()).collect();
    let rep = report::build(runs).unwrap();
    for scenario in rep.scenarios() {
        assert_every_series_drawn(
            &report::fig3_chart(&rep, scenario),
            &format!("Fig. 3 {scenario:?}"),
            100,
        );
        let fig5 = report::fig5_chart(&rep, scenario).expect("MAMBPO runs have model curves");
        assert_every_series_drawn(&fig5, &format!("Fig. 5 {scenario:?}"), 30);
        let svg = fig5.to_svg();
        if scenario == host_trainer::config::ScenarioName::SimpleSpread {
            assert!(
                svg.contains("outside the right axis"),
                "no marked point in Fig. 5"
            );
        }
    }
}
