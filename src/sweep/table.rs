//! The sweep's table: per-pixel MSE and coordinate errors, mean +- std over
//! seeds, as Markdown and CSV.
use super::{records, stored_report, Status, Sweep, Trial};
use crate::error::{Error, Result};
use crate::run::checkpoint;
use crate::run::RunDir;
use crate::system::SystemKind;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Mean and sample standard deviation.
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// The report: per (variant and non-seed grid values) row and system column,
/// train / test per-pixel MSE x 1e-3 as mean +- std over the finished seeds.
/// Returns (markdown, csv).
pub fn report(sweep: &Sweep) -> (String, String) {
    // row label -> system -> (train, test) values
    let mut cells: BTreeMap<(usize, String), BTreeMap<String, Cell>> = BTreeMap::new();
    let mut missing = Vec::new();
    // Rows in the sweep file's order: variants as listed, and within one
    // variant its grid values as listed (not sorted as text).
    let rows: Vec<String> = {
        let mut v: Vec<String> = Vec::new();
        for t in &sweep.trials {
            let label = t.row_label();
            if !v.contains(&label) {
                v.push(label);
            }
        }
        v
    };
    let mut systems: Vec<String> = Vec::new();
    // Per system, the learned-nothing reference rows, from the first finished trial
    // whose eval.json has it (it depends on the data only).
    let mut references: BTreeMap<String, crate::eval::ReferenceMse> = BTreeMap::new();
    // Per system, its first finished trial (to read the reference from its
    // data when no eval.json has it).
    let mut first_done: BTreeMap<String, &Trial> = BTreeMap::new();
    // Trials read from the records folder, and records that could not be.
    let (mut recorded, mut ignored) = (0usize, Vec::new());
    // Per finished trial, the machines that trained it.
    let mut trained_on: Vec<Vec<String>> = Vec::new();
    for (i, t) in sweep.trials.iter().enumerate() {
        if !systems.contains(&t.system.to_string()) {
            systems.push(t.system.to_string());
        }
        let label = t.row_label();
        let order = rows.iter().position(|r| *r == label).unwrap_or(0);
        let entry = cells
            .entry((order, label))
            .or_default()
            .entry(t.system.to_string())
            .or_default();
        let (status, record) = sweep.status_with_record(i);
        let r = match (status, record) {
            (Status::Done, _) => {
                let state = checkpoint::load_state(&RunDir::new(&t.dir).latest());
                trained_on.push(state.map(|s| s.machines).unwrap_or_default());
                stored_report(&t.dir)
            }
            (Status::Recorded, Ok(Some(r))) => {
                recorded += 1;
                trained_on.push(r.machines);
                Some(r.eval)
            }
            // A record that is there but cannot stand for the trial is
            // said, not silently passed over.
            (_, Err(e)) => {
                ignored.push(e.to_string());
                None
            }
            _ => None,
        };
        match (status, r) {
            (Status::Done | Status::Recorded, Some(r)) => {
                first_done.entry(t.system.to_string()).or_insert(t);
                if let Some(f) = r.reference {
                    references.entry(t.system.to_string()).or_insert(f);
                }
                entry.train.push(r.train_mse * 1e3);
                entry.test.push(r.test_mse * 1e3);
                entry.diverged.0 += r.diverged.1;
                entry.diverged.1 += r.windows.1;
                if let Some(h) = &r.horizon {
                    let in_view = h.in_view.as_ref().map(|v| v.vpt_median);
                    entry.vpt.push((h.all.vpt_median, h.steps, in_view));
                }
                entry.coords.push(
                    r.coordinates
                        .iter()
                        .map(|c| {
                            let unit = match c.kind {
                                crate::system::CoordKind::Angle => "rad",
                                crate::system::CoordKind::Position => "m",
                            };
                            (c.name.clone(), c.median_error, unit)
                        })
                        .collect(),
                );
            }
            (s, _) => missing.push((t.name.clone(), s)),
        }
    }
    let mut md = format!(
        "# Sweep `{}`: per-pixel MSE x 1e-3, train / test\n\nMean +- sample std over the finished seeds (n; no spread for one), RK4 over 5-frame windows (HGN: leapfrog, its own integrator; docs/paper.md).\n\n",
        sweep.path.display()
    );
    let mut csv = String::from(
        "variant,system,n,train_mean,train_std,test_mean,test_std,coordinate_median_errors,test_windows_diverged,vpt_median_mean,vpt_in_view_median_mean\n",
    );
    md.push_str(&table_head(&systems));
    let (mut paper_rows, mut coord_rows) = (String::new(), String::new());
    let mut vpt_rows = String::new();
    // The paper's numbers, where the sweep has one of its systems.
    let any_paper = systems
        .iter()
        .any(|s| s.parse::<SystemKind>().is_ok_and(|k| k.is_paper()));
    for ((_, label), by_system) in &cells {
        let named = crate::paper::VARIANTS.iter().find(|(v, _)| v == label);
        let shown = match named {
            Some((v, name)) => format!("{name} (`{v}`)"),
            None => label.clone(),
        };
        coord_rows.push_str(&format!("| {shown} |"));
        for s in &systems {
            let cell = by_system.get(s).map(|c| coordinate_cell(&c.coords));
            coord_rows.push_str(&format!(" {} |", cell.unwrap_or_else(|| "-".into())));
        }
        coord_rows.push('\n');
        vpt_rows.push_str(&format!("| {shown} |"));
        for s in &systems {
            let cell = by_system.get(s).map(vpt_cell);
            vpt_rows.push_str(&format!(" {} |", cell.unwrap_or_else(|| "-".into())));
        }
        vpt_rows.push('\n');
        md.push_str(&format!("| {shown} |"));
        if let Some((v, _)) = named.filter(|_| any_paper) {
            paper_rows.push_str(&format!("| {shown} |"));
            for s in &systems {
                let cell = s
                    .parse::<SystemKind>()
                    .ok()
                    .and_then(|k| crate::paper::paper_mse(k, v))
                    .unwrap_or("-");
                paper_rows.push_str(&format!(" {cell} |"));
            }
            paper_rows.push('\n');
        }
        for s in &systems {
            match by_system.get(s) {
                Some(cell) if !cell.train.is_empty() => {
                    let n = cell.train.len();
                    let ((a, b), (c, d)) = (mean_std(&cell.train), mean_std(&cell.test));
                    // A diverged rollout is the paper's "diverged": said in
                    // the cell, next to the MSE of the windows that held.
                    let diverged = match cell.diverged {
                        (0, _) => String::new(),
                        (k, of) => format!("; RK4 diverged on {k} of {of} test windows, left out"),
                    };
                    // One seed has no spread to show.
                    md.push_str(&if n > 1 {
                        format!(" {a:.3} +- {b:.3} / {c:.3} +- {d:.3} (n={n}{diverged}) |")
                    } else {
                        format!(" {a:.3} / {c:.3} (n=1{diverged}) |")
                    });
                    let errs: Vec<String> = coordinate_means(&cell.coords)
                        .iter()
                        .map(|(name, mean, _, _)| format!("{name}={mean}"))
                        .collect();
                    let vpt = match cell.vpt.as_slice() {
                        [] => String::new(),
                        v => mean_std(&v.iter().map(|x| x.0).collect::<Vec<_>>())
                            .0
                            .to_string(),
                    };
                    let in_view = match cell.in_view_vpt() {
                        Some(v) => mean_std(&v).0.to_string(),
                        None => String::new(),
                    };
                    csv.push_str(&format!(
                        "{label},{s},{n},{a},{b},{c},{d},{},{},{vpt},{in_view}\n",
                        errs.join(";"),
                        cell.diverged.0
                    ));
                }
                Some(_) => md.push_str(" not finished |"),
                None => md.push_str(" - |"),
            }
        }
        md.push('\n');
    }
    // Trials evaluated before eval.json had the reference: from their data.
    for (s, t) in first_done {
        if let std::collections::btree_map::Entry::Vacant(e) = references.entry(s) {
            if let Some(f) = reference_from_data(t) {
                e.insert(f);
            }
        }
    }
    if !references.is_empty() {
        // Two rows that learned nothing, so that a failed variant reads
        // against them: near "black frames" means it draws nothing.
        let reference_row = |name: &str, pick: fn(&crate::eval::ReferenceMse) -> (f64, f64)| {
            let mut row = format!("| *{name}* |");
            for s in &systems {
                row.push_str(&match references.get(s) {
                    Some(f) => {
                        let (a, b) = pick(f);
                        format!(" {:.3} / {:.3} |", a * 1e3, b * 1e3)
                    }
                    None => " - |".into(),
                });
            }
            row + "\n"
        };
        md.push_str(&reference_row("black frames (draws nothing)", |f| f.black));
        md.push_str(&reference_row("the mean training frame", |f| f.mean_frame));
    }
    if !missing.is_empty() {
        // Pending trials are only counted; the others are named, a failed
        // one first, since it needs a look.
        let named: Vec<String> = [
            Status::Failed,
            Status::Running,
            Status::Partial,
            Status::Done,
        ]
        .iter()
        .flat_map(|want| {
            missing
                .iter()
                .filter(move |(_, s)| s == want)
                .map(|(n, s)| format!("{n} ({})", format!("{s:?}").to_lowercase()))
        })
        .collect();
        let pending = missing
            .iter()
            .filter(|(_, s)| *s == Status::Pending)
            .count();
        md.push_str(&format!(
            "\nNot in the table: {} of {} trials{}{}.\n",
            missing.len(),
            sweep.trials.len(),
            if named.is_empty() {
                String::new()
            } else {
                format!(": {}", named.join(", "))
            },
            if pending > 0 {
                format!(
                    "{}{pending} pending",
                    if named.is_empty() { ", " } else { "; " }
                )
            } else {
                String::new()
            }
        ));
    }
    if recorded > 0 {
        if let Some(dir) = &sweep.records {
            md.push_str(&format!(
                "\nFinished elsewhere, read from their records in `{}`: {recorded} of the trials in the table.\n",
                dir.display()
            ));
        }
    }
    md.push_str(&machines_note(&trained_on));
    for why in &ignored {
        md.push_str(&format!("\nA record left out: {why}.\n"));
    }
    if !paper_rows.is_empty() {
        md.push_str("\nThe paper's numbers for the same rows (docs/paper.md; its training schedules, not this sweep's):\n\n");
        md.push_str(&table_head(&systems));
        md.push_str(&paper_rows);
    }
    md.push_str("\nLearned coordinates against the truth: median test error after the affine fit (`lagvae eval`), mean over the finished seeds, the worst seed in brackets:\n\n");
    md.push_str(&table_head(&systems));
    md.push_str(&coord_rows);
    md.push_str("\nValid prediction time: median steps of an RK4 (HGN: leapfrog) rollout from two test frames before a frame's per-pixel MSE first exceeds the mean training frame's (`lagvae eval`, docs/training.md), mean +- std over the seeds whose eval has it; where some true rollouts leave the view (a cart driven out by a constant force), which cuts every model's rollout alike, `in view` is the same over the rollouts that stay in it:\n\n");
    md.push_str(&table_head(&systems));
    md.push_str(&vpt_rows);
    (md, csv)
}

/// The header and rule of a table with one column per system.
fn table_head(systems: &[String]) -> String {
    format!(
        "| model |{}\n|---|{}\n",
        systems
            .iter()
            .map(|s| format!(" {s} |"))
            .collect::<String>(),
        "---|".repeat(systems.len())
    )
}

/// Per coordinate (in the first seed's order): name, mean and worst median
/// error over the seeds, unit.
fn coordinate_means(
    seeds: &[Vec<(String, f64, &'static str)>],
) -> Vec<(String, f64, f64, &'static str)> {
    let Some(first) = seeds.first() else {
        return Vec::new();
    };
    first
        .iter()
        .map(|(name, _, unit)| {
            let errs: Vec<f64> = seeds
                .iter()
                .filter_map(|s| s.iter().find(|c| c.0 == *name).map(|c| c.1))
                .collect();
            let mean = errs.iter().sum::<f64>() / errs.len() as f64;
            let worst = errs.iter().cloned().fold(f64::NAN, f64::max);
            (name.clone(), mean, worst, *unit)
        })
        .collect()
}

/// One cell of the coordinate table.
fn coordinate_cell(seeds: &[Vec<(String, f64, &'static str)>]) -> String {
    if seeds.is_empty() {
        return "not finished".into();
    }
    let means = coordinate_means(seeds);
    if means.is_empty() {
        return "no fit (a Cartesian or abstract latent)".into();
    }
    means
        .iter()
        .map(|(name, mean, worst, unit)| format!("{name} {mean:.3} ({worst:.3}) {unit}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The report's line on the machines that trained its trials (a count per
/// machine when they differ or one is unknown): training repeats bit for
/// bit only where the L1 data cache and SIMD level match
/// ([`crate::host`]), so a reader should know when a table mixes machines.
fn machines_note(trained_on: &[Vec<String>]) -> String {
    const UNKNOWN: &str = "not recorded (trained before machines were kept)";
    let mut count: Vec<(String, usize)> = Vec::new();
    for m in trained_on {
        let name = if m.is_empty() {
            UNKNOWN.to_string()
        } else {
            m.join(", then ")
        };
        match count.iter_mut().find(|(n, _)| *n == name) {
            Some((_, k)) => *k += 1,
            None => count.push((name, 1)),
        }
    }
    // The most used machine first, the unknown last.
    count.sort_by_key(|(n, k)| (n == UNKNOWN, std::cmp::Reverse(*k)));
    match count.as_slice() {
        [] => String::new(),
        [(one, _)] if !trained_on[0].is_empty() => format!("\nTrained on: {one}.\n"),
        _ => format!(
            "\nTrained on (a trial repeats bit for bit where the L1 data cache and SIMD level are the same, not elsewhere): {}.\n",
            count
                .iter()
                .map(|(n, k)| format!("{n}: {k} {}", if *k == 1 { "trial" } else { "trials" }))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    }
}

/// Writes `report.md` and `report.csv` in the sweep folder (and, with a
/// records folder, the records of the trials finished here); returns the
/// report's paths.
pub fn write_report(sweep: &Sweep) -> Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(&sweep.out).map_err(|e| Error::io(&sweep.out, e))?;
    // Every trial finished here gets its record if it has none, so a
    // records folder also gathers trials finished before it was named.
    // One that cannot be recorded is said in the report, which still counts
    // it from its run folder.
    let mut unrecorded = Vec::new();
    for i in 0..sweep.trials.len() {
        if sweep.status(i) == Status::Done {
            if let Some(r) = stored_report(&sweep.trials[i].dir) {
                if let Err(e) = records::ensure(sweep, i, &r) {
                    unrecorded.push(format!(
                        "\nNo record written for trial '{}': {e}.\n",
                        sweep.trials[i].name
                    ));
                }
            }
        }
    }
    let (mut md, csv) = report(sweep);
    md.extend(unrecorded);
    let (pm, pc) = (sweep.out.join("report.md"), sweep.out.join("report.csv"));
    crate::files::write_atomically(&pm, |f| f.write_all(md.as_bytes()))?;
    crate::files::write_atomically(&pc, |f| f.write_all(csv.as_bytes()))?;
    Ok((pm, pc))
}

/// The finished seeds of one table cell.
#[derive(Default)]
struct Cell {
    /// Train MSE x 1e-3 per seed.
    train: Vec<f64>,
    /// Test MSE x 1e-3 per seed.
    test: Vec<f64>,
    /// Per seed, the learned coordinates' median test errors (name, error,
    /// unit) after the fit.
    coords: Vec<Vec<(String, f64, &'static str)>>,
    /// Test windows whose rollout diverged, and test windows, summed over
    /// the seeds.
    diverged: (usize, usize),
    /// Per seed whose eval.json has it, the median valid prediction time
    /// in steps, the rollouts' steps, and the median over the rollouts
    /// whose truth stays in view (None where none leaves it).
    vpt: Vec<(f64, usize, Option<f64>)>,
}

impl Cell {
    /// Every seed's in-view median VPT, where every seed has one (None
    /// where some seed's eval lacks it, or none has a VPT).
    fn in_view_vpt(&self) -> Option<Vec<f64>> {
        let v: Option<Vec<f64>> = self.vpt.iter().map(|x| x.2).collect();
        v.filter(|v| !v.is_empty())
    }
}

/// One cell of the valid-prediction-time table: the median VPT, mean over
/// the seeds that have it (their count), then the same over the rollouts
/// that stay in view where every seed has that.
fn vpt_cell(cell: &Cell) -> String {
    let spread = |v: &[f64]| {
        let (m, s) = mean_std(v);
        if v.len() > 1 {
            format!("{m:.1} +- {s:.1}")
        } else {
            format!("{m:.1}")
        }
    };
    match cell.vpt.as_slice() {
        [] if cell.train.is_empty() => "not finished".into(),
        [] => "not evaluated".into(),
        v => {
            let all: Vec<f64> = v.iter().map(|x| x.0).collect();
            let mut out = format!("{} of {} (n={})", spread(&all), v[0].1, v.len());
            if let Some(iv) = cell.in_view_vpt() {
                out.push_str(&format!("; in view {}", spread(&iv)));
            }
            out
        }
    }
}

/// The learned-nothing reference ([`crate::eval::reference_mse`]) of a trial's
/// data folder; None when its config does not load or its data is missing.
fn reference_from_data(t: &Trial) -> Option<crate::eval::ReferenceMse> {
    let cfg = t.load_config().ok()?;
    let train = crate::run::load_split(&cfg, "train").ok()?;
    let test = crate::run::load_split(&cfg, "test").ok()?;
    Some(crate::eval::reference_mse(
        &train,
        &test,
        cfg.train.t_pred + 1,
    ))
}

#[cfg(test)]
mod tests {
    use super::{vpt_cell, Cell};

    fn cell(vpt: Vec<(f64, usize, Option<f64>)>) -> Cell {
        Cell {
            train: vec![1.0; vpt.len().max(1)],
            vpt,
            ..Cell::default()
        }
    }

    #[test]
    fn the_vpt_cell_adds_the_in_view_median_only_where_every_seed_has_it() {
        assert_eq!(
            vpt_cell(&cell(vec![(14.0, 60, Some(30.0)), (16.0, 60, Some(40.0))])),
            "15.0 +- 1.4 of 60 (n=2); in view 35.0 +- 7.1"
        );
        assert_eq!(
            vpt_cell(&cell(vec![(20.0, 60, Some(37.0))])),
            "20.0 of 60 (n=1); in view 37.0"
        );
        // The pendulum's truth never leaves the view; one seed without it
        // (an older eval) makes no in-view mean of the others.
        assert_eq!(vpt_cell(&cell(vec![(27.5, 60, None)])), "27.5 of 60 (n=1)");
        assert_eq!(
            vpt_cell(&cell(vec![(14.0, 60, Some(30.0)), (16.0, 60, None)])),
            "15.0 +- 1.4 of 60 (n=2)"
        );
        assert_eq!(vpt_cell(&cell(vec![])), "not evaluated");
        assert_eq!(vpt_cell(&Cell::default()), "not finished");
    }
}
