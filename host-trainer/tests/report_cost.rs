//! The cost estimate from benchmark files, against hand arithmetic.

use host_trainer::config::{Algo, ScenarioName};
use host_trainer::lab::experiments::cost::{estimate, read_bench};
use host_trainer::lab::experiments::manifest::Manifest;

mod common;
use common::scratch;

#[test]
fn runs_are_priced_with_the_matching_benchmark() {
    let root = scratch("cost");
    // MASAC G=1 file with a 1-thread and a 2-thread result: the 1-thread one (80 ms) is used.
    let masac = root.join("masac.json");
    std::fs::write(
        &masac,
        r#"{"config":{"algo":"masac","scenario":"simple_spread","grad_steps":1,"threads":2},
            "results":[{"threads":1,"ms_per_env_step":80.0},{"threads":2,"ms_per_env_step":50.0}]}"#,
    )
    .unwrap();
    // MAMBPO file: the result with every shortcut on, what training runs (1440 ms), is used,
    // whatever the (retired) switches of the benchmarked config say.
    let mambpo = root.join("mambpo.json");
    std::fs::write(
        &mambpo,
        r#"{"config":{"algo":"mambpo","scenario":"simple_tag_coop","grad_steps":10,
                      "model_chosen_member_only":true,"model_drawn_rows_only":false},
            "results":[{"chosen_member_only":false,"drawn_rows_only":false,"ms_per_env_step":4000.0},
                       {"chosen_member_only":true,"drawn_rows_only":false,"ms_per_env_step":2100.0},
                       {"chosen_member_only":true,"drawn_rows_only":true,"critic_rows_only":false,"ms_per_env_step":1700.0},
                       {"chosen_member_only":true,"drawn_rows_only":true,"critic_rows_only":true,"ms_per_env_step":1440.0}]}"#,
    )
    .unwrap();
    let f1 = read_bench(&masac).unwrap();
    assert_eq!(
        (f1.algo, f1.grad_steps, f1.ms_per_env_step),
        (Algo::Masac, 1, 80.0)
    );
    let f2 = read_bench(&mambpo).unwrap();
    assert_eq!(
        (f2.scenario, f2.ms_per_env_step),
        (ScenarioName::SimpleTagCoop, 1440.0)
    );

    let manifest = r#"
name = "c"
runs_dir = "r"
[[group]]
algorithm = "masac"
grad_steps = 1
scenarios = ["spread", "tag"]
seeds = [0]
episodes = 1800
[[group]]
algorithm = "mambpo"
grad_steps = 10
scenarios = ["tag"]
seeds = [0, 1]
episodes = 100
[[group]]
algorithm = "masac"
grad_steps = 10
scenarios = ["tag"]
seeds = [0]
episodes = 100
"#;
    let runs = Manifest::parse(manifest).unwrap().runs().unwrap();
    let est = estimate(&runs, &[f1, f2]);
    // MASAC G=1: 1800 episodes = 45,000 steps × 80 ms = 3600 s = 1 h, for spread and (with the
    // spread figure) tag. MAMBPO: 2500 steps × 1.44 s = 3600 s = 1 h each. MASAC G=10: no figure.
    let hours: Vec<Option<f64>> = est.runs.iter().map(|r| r.hours).collect();
    assert_eq!(hours, [Some(1.0), Some(1.0), Some(1.0), Some(1.0), None]);
    assert_eq!(est.runs[0].env_steps, 45_000);
    assert!(!est.runs[0].other_scenario);
    assert!(
        est.runs[1].other_scenario,
        "tag priced with the spread benchmark"
    );
    assert_eq!(est.unpriced, 1);
    assert!((est.total_hours - 4.0).abs() < 1e-12);
    // Two at a time: 4 h / 2 = 2 h; eight at a time cannot beat the longest run (1 h).
    assert!((est.wall_hours(2) - 2.0).abs() < 1e-12);
    assert!((est.wall_hours(8) - 1.0).abs() < 1e-12);

    // A PyTorch file (`bench.py --json`, here as if run with --device cuda): median.wall_ms.
    let gpu = root.join("gpu.json");
    std::fs::write(
        &gpu,
        r#"{"args":{"algo":"masac","scenario":"tag","grad_steps":10,"threads":2,"device":"cuda"},
            "median":{"wall_ms":72.0,"rollout_ms":0.0}}"#,
    )
    .unwrap();
    let f3 = read_bench(&gpu).unwrap();
    assert_eq!(
        (f3.algo, f3.grad_steps, f3.scenario, f3.device.as_str()),
        (Algo::Masac, 10, ScenarioName::SimpleTagCoop, "cuda")
    );
    // The MASAC G=10 run (100 episodes = 2500 steps × 72 ms = 180 s = 0.05 h) is now priced.
    let est = estimate(&runs, &[read_bench(&masac).unwrap(), f3]);
    assert_eq!(est.runs[4].hours.map(|h| (h * 1e6).round()), Some(50_000.0));
    std::fs::write(
        root.join("gpu_bad.json"),
        r#"{"args":{"algo":"masac"},"median":{}}"#,
    )
    .unwrap();
    let e = read_bench(&root.join("gpu_bad.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("scenario"), "{e}");

    std::fs::write(root.join("bad.json"), r#"{"config":{"algo":"ppo"}}"#).unwrap();
    let e = read_bench(&root.join("bad.json")).unwrap_err().to_string();
    assert!(e.contains("bad.json") && e.contains("algo"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}
