//! `report/index.md`: the reproduction's results as a value and its Markdown.
use super::{CommittedTable, Mode, ReproduceOptions};
use crate::control::ControlSummary;
use crate::eval::EvalReport;
use crate::paper::paper_mse;
use crate::run::RunDir;
use crate::sweep::Sweep;
use crate::system::SystemKind;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One success-rate measurement of the report.
pub(crate) struct ControlRow {
    /// Its folder under the system's report folder.
    pub(crate) dir: String,
    pub(crate) steps: usize,
    pub(crate) summary: ControlSummary,
}

/// What one system's reproduction produced.
pub(crate) struct SystemResult {
    pub(crate) system: SystemKind,
    pub(crate) main: RunDir,
    pub(crate) reused_pretrained: bool,
    pub(crate) eval: EvalReport,
    pub(crate) controls: Vec<ControlRow>,
    /// The config's tuned gains, if any.
    pub(crate) tuned: Option<crate::run::config::TunedGains>,
    /// `lagvae tune` on the main model: auto settings chosen on seed 0,
    /// reported on seed 1.
    pub(crate) tune: crate::control::tune::TuneSummary,
    pub(crate) figures: Vec<(String, PathBuf)>,
    pub(crate) stages: Vec<(String, f64)>,
}

/// A path relative to the report folder, for links.
pub(crate) fn rel(out: &Path, p: &Path) -> String {
    let (a, b) = (std::path::absolute(out), std::path::absolute(p));
    match (a, b) {
        (Ok(a), Ok(b)) => match b.strip_prefix(&a) {
            Ok(r) => r.display().to_string(),
            Err(_) => b.display().to_string(),
        },
        _ => p.display().to_string(),
    }
}

/// What `report/index.md` is made of.
pub(crate) struct Report<'a> {
    pub(crate) opts: &'a ReproduceOptions,
    pub(crate) results: &'a [SystemResult],
    pub(crate) sweep: &'a Sweep,
    pub(crate) sweep_md: &'a Path,
    /// This run's sweep table as CSV.
    pub(crate) sweep_csv: &'a str,
    /// The budget tables of the committed records.
    pub(crate) committed: &'a [CommittedTable],
    pub(crate) failed: &'a [usize],
    pub(crate) sweep_s: f64,
    pub(crate) total_s: f64,
}

impl Report<'_> {
    /// The report as Markdown, its links relative to the report folder.
    pub(crate) fn to_markdown(&self) -> String {
        let Report {
            opts,
            results,
            sweep,
            sweep_md,
            committed,
            failed,
            sweep_s,
            total_s,
            ..
        } = *self;
        let mut md = String::new();
        let _ = writeln!(
            md,
            "# lagvae: reproduction of Zhong & Leonard (NeurIPS 2020)\n"
        );
        let cmd = self.command();
        let _ = writeln!(
            md,
            "Made by `{cmd}` in {:.1} min on {} cores.\n",
            total_s / 60.0,
            crate::data::generate::default_workers()
        );
        if opts.mode == Mode::Quick {
            let _ = writeln!(
            md,
            "> **Quick mode: small budgets, not the paper's.** Data of 64 initial conditions (8 for the ablations), trainings of 10 epochs (1 for each ablation trial, one seed), 10 control starts, 4 trajectories per horizon curve. Models under `pretrained/` are reused as they are. The numbers below check that every stage runs; only those of pretrained models say anything about the method. The full run is `lagvae reproduce`.\n"
        );
        }
        let _ = writeln!(
            md,
            "## Per-pixel MSE x 1e-3 of the main model (train / test, RK4, 5-frame windows)\n"
        );
        let _ = writeln!(md, "| system | model | ours | paper |\n|---|---|---|---|");
        for r in results {
            let _ = writeln!(
                md,
                "| {} | {} | {:.3} / {:.3}{} | {} |",
                r.system,
                if r.reused_pretrained {
                    format!("`{}` (pretrained)", r.main.root.display())
                } else {
                    format!("`{}`", r.main.root.display())
                },
                r.eval.train_mse * 1e3,
                r.eval.test_mse * 1e3,
                r.eval
                    .diverged_note()
                    .map(|n| format!(" ({n})"))
                    .unwrap_or_default(),
                paper_mse(r.system, "cavae").unwrap_or("-")
            );
        }
        let _ = writeln!(md, "\n## Learned coordinates against the truth (test frames, after a sign/offset fit, scale for positions)\n");
        let _ = writeln!(md, "| system | coordinate | median error | p90 error | corr(V learned, V true) |\n|---|---|---|---|---|");
        for r in results {
            for c in &r.eval.coordinates {
                let _ = writeln!(
                    md,
                    "| {} | {} | {:.4} | {:.4} | {} |",
                    r.system,
                    c.name,
                    c.median_error,
                    c.p90_error,
                    r.eval
                        .potential_corr
                        .map_or("-".into(), |v| format!("{v:.4}"))
                );
            }
        }
        let _ = writeln!(
            md,
            "\n## How far the main model predicts (valid prediction time, docs/training.md)\n"
        );
        let _ = writeln!(md, "| system | rollouts | median VPT (steps) | mean | 10-90 % | median VPT, the truth in view throughout | per-pixel MSE x 1e-3 at steps |\n|---|---|---|---|---|---|---|");
        for r in results {
            match &r.eval.horizon {
                Some(h) => {
                    let a = &h.all;
                    let at: Vec<String> = a
                        .mse_at
                        .iter()
                        .map(|(k, e)| format!("{k}: {:.2}", e * 1e3))
                        .collect();
                    // Rollouts cut where the truth left the view cap the
                    // median alike for every model; the rest compare.
                    let in_view = h
                        .in_view
                        .as_ref()
                        .map_or("the same (none left the view)".into(), |v| {
                            format!("{:.1} ({} rollouts)", v.vpt_median, v.rollouts)
                        });
                    let _ = writeln!(
                        md,
                        "| {} | {} of {} steps | {:.1} | {:.1} | {:.0}-{:.0} | {in_view} | {} |",
                        r.system,
                        a.rollouts,
                        h.steps,
                        a.vpt_median,
                        a.vpt_mean,
                        a.vpt_p10,
                        a.vpt_p90,
                        at.join(", ")
                    );
                }
                None => {
                    let _ = writeln!(md, "| {} | not measured | | | | | |", r.system);
                }
            }
        }
        if !committed.is_empty() {
            let _ = writeln!(
                md,
                "\n## The ablation tables at a budget, from the committed records (docs/paper.md)\n"
            );
            let _ = writeln!(md, "Every variant, 3 seeds, the same budget of epochs for all, trained on the machines each table names and kept as records (a few kB per trial: config, budget, commit, eval); the paper's numbers, from its full schedules, below each. The `_vpt` sweeps trained the trials again for the valid prediction time, which the older records lack; their `n` says how many seeds each row has so far. Regenerate one with `lagvae sweep FILE --report --records DIR`, or train it again with `lagvae reproduce --budget epochs=N` (docs/sweeps.md).\n");
            for t in committed {
                let _ = writeln!(
                    md,
                    "From `{}` with the records in `{}`:\n",
                    t.sweep.display(),
                    t.records.display()
                );
                for line in t.md.lines() {
                    // Its headings below this section's.
                    match line.strip_prefix("# ") {
                        Some(title) => {
                            let _ = writeln!(md, "### {title}");
                        }
                        None => {
                            let _ = writeln!(md, "{line}");
                        }
                    }
                }
            }
        }
        let _ = writeln!(
            md,
            "\n## This run's ablation sweep{}\n",
            match opts.mode {
                Mode::Quick =>
                    " (a pipeline check: 1 epoch on 8 initial conditions, not a comparison)",
                _ => "",
            }
        );
        let _ = writeln!(
        md,
        "From the sweep `{}` ({} trials, {:.1} min, run folders in `{}`; table in [{}]({}) and `ablations.csv`). Per-pixel MSE x 1e-3, train / test:\n",
        rel(&opts.out, &sweep.path),
        sweep.trials.len(),
        sweep_s / 60.0,
        sweep.out.display(),
        rel(&opts.out, sweep_md),
        rel(&opts.out, sweep_md)
    );
        if let Ok(text) = std::fs::read_to_string(sweep_md) {
            // The table without its own title.
            for line in text.lines().skip_while(|l| !l.starts_with('|')) {
                let _ = writeln!(md, "{line}");
            }
        }
        if !failed.is_empty() {
            let names: Vec<&str> = failed
                .iter()
                .map(|&i| sweep.trials[i].name.as_str())
                .collect();
            let _ = writeln!(
                md,
                "\nFailed trials (their `error.txt` says why): {}.",
                names.join(", ")
            );
        }
        let _ = writeln!(
            md,
            "\n## Energy-based control from images (docs/paper.md)\n"
        );
        let _ = writeln!(
        md,
        "Random starts from the data distribution (seed 1: every setting chosen by trying, the default auto setting, each model's `control.auto` and `control.tuned`, was chosen on seed 0's), with the paper's gains, with gains derived from the learned mass matrix at the goal (`--gains auto`, docs/control.md; with the frequency, damping and filter a model's config chose for it in `control.auto`, else the defaults) and, where a model's config has them (`control.tuned`), gains tuned for that model; success: every coordinate within 0.1 (rad or m) of the goal and |velocity| < 0.5 over the last 20 steps. The paper used 100 steps and judged one start by eye.\n"
    );
        let _ = writeln!(md, "| system | gains | steps | starts | success rate | steps clipped (mean) | summary |\n|---|---|---|---|---|---|---|");
        for r in results {
            for row in &r.controls {
                let (steps, s) = (row.steps, &row.summary);
                let clipped = s
                    .results
                    .iter()
                    .map(|x| x.clipped_steps as f64)
                    .sum::<f64>()
                    / s.results.len() as f64;
                let path = opts
                    .out
                    .join(r.system.name())
                    .join(&row.dir)
                    .join("summary.json");
                let gains = format!(
                    "{} (Kp {:?}, Kd {:?}{}{})",
                    s.gain_set,
                    s.gains.kp,
                    s.gains.kd,
                    if s.gains.mass.is_some() {
                        ", x M(q*)"
                    } else {
                        ""
                    },
                    match &s.velocity_filter {
                        Some(f) => format!(
                            "; filter alpha {}, beta {}, {:?}",
                            f.0.alpha, f.0.beta, f.0.predict
                        ),
                        None => String::new(),
                    }
                );
                let _ = writeln!(
                    md,
                    "| {} | {gains} | {steps} | {} | {:.0} % | {clipped:.1} | [summary.json]({}) |",
                    r.system,
                    s.starts,
                    100.0 * s.success_rate,
                    rel(&opts.out, &path)
                );
            }
        }
        for r in results {
            if let Some(t) = &r.tuned {
                let _ = writeln!(md, "\nTuned gains of the {} model: {}", r.system, t.note);
            }
        }
        let _ = writeln!(
            md,
            "\n`lagvae tune` (docs/control.md): each of its grid's settings of `--gains auto` (frequency, damping, velocity filter) on the seed-0 starts, the best then on the seed-1 starts above, 100 steps:\n\n| system | settings | at >= 90 % | chosen (omega, zeta, filter) | seed 0 | held out (seed 1) | summary |\n|---|---|---|---|---|---|---|"
        );
        for r in results {
            let t = &r.tune;
            let b = t.best();
            let path = opts
                .out
                .join(r.system.name())
                .join("tune")
                .join("summary.json");
            let _ = writeln!(
                md,
                "| {} | {} | {} | {}, {}, {} | {:.0} % | {:.0} % | [summary.json]({}) |",
                r.system,
                t.tried.len(),
                t.tried.iter().filter(|x| x.success_rate >= 0.9).count(),
                b.omega,
                b.zeta,
                match &b.filter {
                    Some(f) => format!("({}, {})", f.alpha, f.beta),
                    None => "none".into(),
                },
                100.0 * b.success_rate,
                100.0 * t.held_out_success_rate,
                rel(&opts.out, &path)
            );
        }
        for r in results {
            let _ = writeln!(md, "\n## {}\n", r.system);
            let stages: Vec<String> = r
                .stages
                .iter()
                .map(|(n, s)| format!("{n} {s:.0} s"))
                .collect();
            let _ = writeln!(md, "Wall time: {}.\n", stages.join(", "));
            for (caption, path) in &r.figures {
                if path.is_file() {
                    let _ = writeln!(
                        md,
                        "**{caption}**\n\n![{caption}]({})\n",
                        rel(&opts.out, path)
                    );
                }
            }
        }
        md
    }

    /// The command that made the report.
    fn command(&self) -> String {
        format!(
            "lagvae reproduce{} --system {}",
            self.opts.mode.flag(),
            self.opts
                .systems
                .iter()
                .map(|s| s.name())
                .collect::<Vec<_>>()
                .join(" --system ")
        )
    }

    /// The report's numbers as JSON (`report/summary.json`), for scripts.
    pub(crate) fn to_summary_json(&self) -> String {
        let systems: Vec<serde_json::Value> = self
            .results
            .iter()
            .map(|r| {
                let e = &r.eval;
                serde_json::json!({
                    "system": r.system.name(),
                    "model": r.main.root.display().to_string(),
                    "reused_pretrained": r.reused_pretrained,
                    "train_mse": e.train_mse,
                    "test_mse": e.test_mse,
                    "paper_mse_x1e3": paper_mse(r.system, "cavae"),
                    "coordinates": e.coordinates.iter().map(|c| serde_json::json!({
                        "name": c.name,
                        "median_error": c.median_error,
                        "p90_error": c.p90_error,
                    })).collect::<Vec<_>>(),
                    "potential_corr": e.potential_corr,
                    "horizon": e.horizon,
                    "control": r.controls.iter().map(|c| serde_json::json!({
                        "dir": c.dir,
                        "gain_set": c.summary.gain_set,
                        "gains": c.summary.gains,
                        "steps": c.steps,
                        "starts": c.summary.starts,
                        "success_rate": c.summary.success_rate,
                        "seed": c.summary.seed,
                    })).collect::<Vec<_>>(),
                    "tune": serde_json::json!({
                        "chosen": r.tune.best(),
                        "settings": r.tune.tried.len(),
                        "choose_seed": r.tune.choose_seed,
                        "report_seed": r.tune.report_seed,
                        "held_out_success_rate": r.tune.held_out_success_rate,
                    }),
                })
            })
            .collect();
        let committed: Vec<serde_json::Value> = self
            .committed
            .iter()
            .map(|t| {
                serde_json::json!({
                    "sweep": t.sweep.display().to_string(),
                    "records": t.records.display().to_string(),
                    "rows": csv_rows(&t.csv),
                })
            })
            .collect();
        let v = serde_json::json!({
            "command": self.command(),
            "minutes": self.total_s / 60.0,
            "systems": systems,
            "ablations": {
                "sweep": self.sweep.path.display().to_string(),
                "failed": self.failed.iter().map(|&i| self.sweep.trials[i].name.clone()).collect::<Vec<_>>(),
                "rows": csv_rows(self.sweep_csv),
            },
            "committed_ablations": committed,
        });
        serde_json::to_string_pretty(&v).expect("serialises")
    }
}

/// A sweep report's CSV as one object per row, keyed by its header (no
/// field holds a comma).
fn csv_rows(csv: &str) -> Vec<serde_json::Map<String, serde_json::Value>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(k, v)| (k.to_string(), serde_json::Value::String(v.to_string())))
                .collect()
        })
        .collect()
}
