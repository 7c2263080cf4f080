//! `reproduce --quick` on one system writes a report whose every link
//! points at a file that exists, and charts are real PNGs.
use lagvae::reproduce::{reproduce, ReproduceOptions};
use lagvae::system::SystemKind;
use lagvae::viz::plots::{render, Chart, Series};
use std::path::PathBuf;

#[test]
fn quick_reproduction_of_one_system_links_only_existing_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let opts = ReproduceOptions {
        systems: vec![SystemKind::Pendulum],
        mode: lagvae::reproduce::Mode::Quick,
        out: out.clone(),
        exe: PathBuf::from(env!("CARGO_BIN_EXE_lagvae")),
        jobs: 2,
        configs: PathBuf::from("configs"),
        work: dir.path().to_path_buf(),
        // No pretrained models here: the quick budget trains one.
        pretrained: dir.path().join("no-pretrained"),
        records: None,
        // The repository's committed records: their table is in the report.
        committed: Some(PathBuf::from("results/sweeps")),
        device: lagvae::run::DeviceChoice::Cpu,
    };
    let index = reproduce(&opts).unwrap();
    let md = std::fs::read_to_string(&index).unwrap();
    assert!(md.contains("Quick mode"), "the report says it is quick");
    // The real (budget) ablation table comes from the committed records,
    // above this run's one-epoch check, and says where it comes from.
    let committed = md
        .find("from the committed records")
        .expect("the committed table");
    let own = md.find("## This run's ablation sweep").expect(&md);
    assert!(committed < own);
    assert!(md.contains("`results/sweeps/pendulum_ablations`"), "{md}");
    assert!(md.contains("(n=3)"), "three seeds per row: {md}");
    // The same numbers for scripts.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let sys = &summary["systems"][0];
    assert_eq!(sys["system"], "pendulum");
    assert!(sys["test_mse"].as_f64().unwrap() > 0.0);
    assert!(sys["horizon"]["all"]["vpt_median"].as_f64().is_some());
    // Control is reported on starts nothing was chosen on, and so is the
    // setting `lagvae tune` chose on seed 0.
    assert!(sys["control"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["seed"] == 1));
    assert_eq!(sys["tune"]["choose_seed"], 0);
    assert_eq!(sys["tune"]["report_seed"], 1);
    assert_eq!(sys["tune"]["settings"], 24);
    assert!(sys["tune"]["held_out_success_rate"].as_f64().is_some());
    assert!(md.contains("`lagvae tune`"), "{md}");
    assert!(!summary["ablations"]["rows"].as_array().unwrap().is_empty());
    let rows = summary["committed_ablations"][0]["rows"]
        .as_array()
        .unwrap();
    let cavae = rows
        .iter()
        .find(|r| r["variant"] == "cavae" && r["system"] == "pendulum")
        .expect("the committed caVAE row");
    assert_eq!(cavae["n"], "3");
    // Every pendulum variant's valid prediction time is among them, PAIG's
    // from a sweep of its own.
    let paig = summary["committed_ablations"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| {
            t["sweep"]
                .as_str()
                .unwrap()
                .ends_with("pendulum_paig_vpt.yaml")
        })
        .flat_map(|t| t["rows"].as_array().unwrap())
        .find(|r| r["variant"] == "paig")
        .expect("the committed PAIG VPT row");
    assert_eq!(paig["n"], "3");
    assert!(
        paig["vpt_median_mean"]
            .as_str()
            .unwrap()
            .parse::<f64>()
            .unwrap()
            > 0.0
    );
    assert!(md.contains("`results/sweeps/pendulum_paig_vpt`"), "{md}");
    let mut links = 0;
    for part in md.split("](").skip(1) {
        let target = &part[..part.find(')').unwrap()];
        assert!(out.join(target).is_file(), "broken link {target}");
        links += 1;
    }
    assert!(links >= 10, "only {links} links in\n{md}");
    // The horizon chart, the ablation table and the control summaries.
    for f in [
        "pendulum/mse_horizon.png",
        "pendulum/potential.png",
        "ablations.md",
        "pendulum/control-100/summary.json",
        "pendulum/tune/summary.json",
        "figures.rrd",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Every variant's prediction strip.
    for v in lagvae::paper::VARIANTS {
        assert!(
            out.join(format!("pendulum/predict_{}.png", v.0)).is_file(),
            "{}",
            v.0
        );
    }
    // Rerunning reuses what is done: nothing is trained twice, so every
    // training's metrics log and checkpoint state stays byte for byte.
    let before = training_files(dir.path());
    assert!(
        before.keys().any(|p| p.ends_with("metrics.jsonl")),
        "the first run trained something: {:?}",
        before.keys()
    );
    reproduce(&opts).unwrap();
    let after = training_files(dir.path());
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>()
    );
    for (path, bytes) in &before {
        assert!(
            &after[path] == bytes,
            "{} changed on the rerun",
            path.display()
        );
    }
}

/// Every metrics.jsonl and checkpoint state.json under `dir`, with its bytes.
fn training_files(dir: &std::path::Path) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.ends_with("metrics.jsonl") || p.ends_with("state.json") {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn charts_draw_their_series_and_refuse_empty_data() {
    let chart = Chart {
        title: "t".into(),
        x_label: "x".into(),
        y_label: "y".into(),
        series: vec![Series::line(
            "a",
            (0..20).map(|i| (i as f64, (i * i) as f64 + 1.0)).collect(),
        )],
        log_y: true,
    };
    let rgb = render(&chart, (300, 200)).unwrap();
    // The first series' colour (31, 119, 180) is drawn somewhere.
    let drawn = rgb.chunks(3).filter(|p| p[0] < 60 && p[2] > 150).count();
    assert!(drawn > 50, "{drawn} pixels of the line");
    let empty = Chart {
        series: vec![Series::line("a", vec![(f64::NAN, 1.0)])],
        ..chart
    };
    let e = render(&empty, (300, 200)).unwrap_err().to_string();
    assert!(e.contains("no finite points"), "{e}");
}
