//! Choosing the frequency, damping and velocity filter of `--gains auto`
//! for one trained model by trying them: every setting of a grid on the
//! random starts of one seed, the best of them run once more on another
//! seed's starts, which nothing was chosen on (the protocol of
//! results/control.md). [`write_auto`] keeps the choice in the run's config
//! as `control.auto`, where `lagvae control --gains auto` finds it.
use super::{
    random_starts, run_episode, Gains, ImageObserver, LearnedControl, MassAt, StartResult,
    VelocityFilter,
};
use crate::error::{Error, Result};
use crate::run::config::{AutoSettings, FilterConfig};
use crate::run::{Config, RunDir};
use crate::sim::Simulator;

/// What `lagvae tune` was asked for.
#[derive(Debug, Clone)]
pub struct TuneRequest {
    /// Which checkpoint of RUN/checkpoints (None: best, else latest).
    pub checkpoint: Option<String>,
    /// Closed-loop natural frequencies tried, rad/s.
    pub omegas: Vec<f64>,
    /// Damping ratios tried.
    pub zetas: Vec<f64>,
    /// Velocity filters tried (None: the plain difference of encodings).
    pub filters: Vec<Option<FilterConfig>>,
    /// Where the learned M is taken, each tried.
    pub mass_ats: Vec<MassAt>,
    /// Random starts per seed.
    pub starts: usize,
    /// Control steps (None: the config's control.steps).
    pub steps: Option<usize>,
    /// Seed of the starts the setting is chosen on.
    pub choose_seed: u64,
    /// Seed of the starts the chosen setting is reported on.
    pub report_seed: u64,
    /// Output folder (None: [`default_dir`]).
    pub dir: Option<std::path::PathBuf>,
    /// Where the model computes.
    pub device: crate::run::DeviceChoice,
}

impl Default for TuneRequest {
    /// The default grid: omega 4, 5, 6, 7; zeta 0.7, 1; no filter or the
    /// learned-prediction filters (0.3, 0.1) and (0.6, 0.3) (24 settings);
    /// 50 starts chosen on seed 0, reported on seed 1.
    fn default() -> Self {
        let learned = |alpha, beta| {
            Some(FilterConfig {
                alpha,
                beta,
                predict: crate::run::config::FilterPrediction::Learned,
            })
        };
        Self {
            checkpoint: None,
            omegas: vec![4.0, 5.0, 6.0, 7.0],
            zetas: vec![0.7, 1.0],
            filters: vec![None, learned(0.3, 0.1), learned(0.6, 0.3)],
            mass_ats: vec![MassAt::Goal],
            starts: 50,
            steps: None,
            choose_seed: 0,
            report_seed: 1,
            dir: None,
            device: Default::default(),
        }
    }
}

/// One setting of the grid and how it did on the choosing seed's starts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tried {
    /// Natural frequency, rad/s.
    pub omega: f64,
    /// Damping ratio.
    pub zeta: f64,
    /// Velocity filter (None: the plain difference).
    pub filter: Option<FilterConfig>,
    /// Where the learned M was taken.
    #[serde(default)]
    pub mass_at: MassAt,
    /// Share of the choosing seed's starts that met the success criterion.
    pub success_rate: f64,
    /// Mean success rate of its neighbours in the grid (the next omega or
    /// zeta up and down, the same filter and mass_at): the tie-break, since a setting
    /// whose neighbours also work is less likely to have won by chance.
    pub neighbours: f64,
    /// Median over the starts of the largest goal error of the last
    /// settling steps: the second tie-break.
    pub median_settle_error: f64,
}

/// What `lagvae tune` writes to RUN/tune/summary.json.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TuneSummary {
    /// System.
    pub system: String,
    /// The checkpoint controlled (its folder).
    pub checkpoint: String,
    /// Random starts per seed.
    pub starts: usize,
    /// Control steps per episode.
    pub steps: usize,
    /// Seed of the starts the setting was chosen on.
    pub choose_seed: u64,
    /// Seed of the starts it is reported on.
    pub report_seed: u64,
    /// Every setting, in grid order (mass_at, filter, omega, zeta).
    pub tried: Vec<Tried>,
    /// Index in `tried` of the chosen setting: the highest success rate,
    /// then the best neighbours, then the lowest median settle error.
    pub chosen: usize,
    /// The chosen setting's success rate on the report seed's starts.
    pub held_out_success_rate: f64,
    /// The chosen setting's episodes on the report seed's starts.
    pub held_out: Vec<StartResult>,
}

impl TuneSummary {
    /// The chosen setting.
    pub fn best(&self) -> &Tried {
        &self.tried[self.chosen]
    }

    /// The chosen setting as `control.auto`, its note saying how it was
    /// chosen (`command`: the command line that chose it).
    pub fn auto_settings(&self, command: &str) -> AutoSettings {
        let b = self.best();
        let top = self
            .tried
            .iter()
            .filter(|t| t.success_rate == b.success_rate)
            .count();
        AutoSettings {
            omega: b.omega,
            zeta: b.zeta,
            filter: b.filter,
            mass_at: b.mass_at,
            note: format!(
                "chosen by `{command}`: {} settings on {} starts of seed {}, {} steps; {:.0} % there ({top} setting(s) at that rate, neighbours {:.0} %); {:.0} % on the {} held-out starts of seed {}",
                self.tried.len(),
                self.starts,
                self.choose_seed,
                self.steps,
                100.0 * b.success_rate,
                100.0 * b.neighbours,
                100.0 * self.held_out_success_rate,
                self.starts,
                self.report_seed
            ),
        }
    }
}

/// Where `lagvae tune` writes: RUN/tune, or RUN/tune-NAME for checkpoint NAME.
pub fn default_dir(run: &RunDir, checkpoint: Option<&str>) -> std::path::PathBuf {
    run.output("tune", checkpoint)
}

/// Runs every setting of the grid on the choosing seed's starts, picks one,
/// runs it on the report seed's starts, and writes the summary to
/// DIR/summary.json (DIR: `req.dir`, else [`default_dir`]).
pub fn tune(run: &RunDir, req: &TuneRequest) -> Result<TuneSummary> {
    check_request(req)?;
    let device = req.device.plain()?;
    let (model, checkpoint, settings, spec) =
        super::load_for_control(run, req.checkpoint.as_deref(), &device)?;
    let steps = req.steps.unwrap_or(settings.steps);
    if steps == 0 {
        return Err(Error::invalid("--steps", "must be at least 1"));
    }
    let learned = LearnedControl::new(&model, &device)?;
    let mut sim = Simulator::new(spec)?;
    let mut observer = ImageObserver::new(&model, &sim, &device, None)?;
    let goal = settings.goal.clone();
    // M at the goal as the controller sees it: the encoded goal image.
    let q_goal = super::Observer::goal(&mut observer, &mut sim, &goal)?;
    let mut episodes = |t: &Tried, seed: u64| {
        let gains = Gains::auto(&learned, &q_goal, t.omega, t.zeta).with_mass_at(t.mass_at);
        observer.set_filter(t.filter.map(VelocityFilter::from));
        random_starts(spec, req.starts, seed)
            .iter()
            .map(|s| {
                observer.reset();
                let ep = run_episode(&mut sim, &mut observer, &learned, s, &goal, &gains, steps)?;
                Ok(StartResult::of(s, &ep))
            })
            .collect::<Result<Vec<_>>>()
    };
    let mut tried = Vec::new();
    for &mass_at in &req.mass_ats {
        for filter in &req.filters {
            for &omega in &req.omegas {
                for &zeta in &req.zetas {
                    let mut t = Tried {
                        omega,
                        zeta,
                        filter: *filter,
                        mass_at,
                        success_rate: 0.0,
                        neighbours: 0.0,
                        median_settle_error: 0.0,
                    };
                    let results = episodes(&t, req.choose_seed)?;
                    t.success_rate = success_rate(&results);
                    t.median_settle_error = median(results.iter().map(|r| r.settle_error));
                    tried.push(t);
                }
            }
        }
    }
    fill_neighbours(&mut tried, req.omegas.len(), req.zetas.len());
    let chosen = choose(&tried);
    let held_out = episodes(&tried[chosen], req.report_seed)?;
    let summary = TuneSummary {
        system: spec.name.to_string(),
        checkpoint,
        starts: req.starts,
        steps,
        choose_seed: req.choose_seed,
        report_seed: req.report_seed,
        tried,
        chosen,
        held_out_success_rate: success_rate(&held_out),
        held_out,
    };
    let dir = req
        .dir
        .clone()
        .unwrap_or_else(|| default_dir(run, req.checkpoint.as_deref()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).expect("a summary serialises");
    crate::files::write_atomically(&path, |f| f.write_all(text.as_bytes()))?;
    Ok(summary)
}

/// Refuses an empty or invalid grid, and a report seed that is the choosing
/// one (the held-out number would not be held out).
fn check_request(req: &TuneRequest) -> Result<()> {
    if req.starts == 0 {
        return Err(Error::invalid("--starts", "must be at least 1"));
    }
    if req.report_seed == req.choose_seed {
        return Err(Error::invalid(
            "--report-seed",
            format!(
                "{} is the seed the setting is chosen on (--choose-seed): the report needs starts nothing was chosen on",
                req.report_seed
            ),
        ));
    }
    for (key, empty) in [
        ("--omega", req.omegas.is_empty()),
        ("--zeta", req.zetas.is_empty()),
        ("--filter", req.filters.is_empty()),
        ("--mass-at", req.mass_ats.is_empty()),
    ] {
        if empty {
            return Err(Error::invalid(key, "needs at least one value"));
        }
    }
    for &o in &req.omegas {
        for &z in &req.zetas {
            crate::run::config::check_auto_gains("--omega/--zeta", o, z)?;
        }
    }
    for f in req.filters.iter().flatten() {
        f.check("--filter")?;
    }
    Ok(())
}

fn success_rate(results: &[StartResult]) -> f64 {
    results.iter().filter(|r| r.success).count() as f64 / results.len() as f64
}

fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v
        .map(|x| if x.is_finite() { x } else { f64::MAX })
        .collect();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Each setting's neighbours' mean success rate; `tried` is in grid order
/// (mass_at and filter, then `n_omega` omegas, then `n_zeta` zetas). A
/// setting alone in its block counts its own rate.
fn fill_neighbours(tried: &mut [Tried], n_omega: usize, n_zeta: usize) {
    let rates: Vec<f64> = tried.iter().map(|t| t.success_rate).collect();
    let block = n_omega * n_zeta;
    for (i, t) in tried.iter_mut().enumerate() {
        let (base, o, z) = (i / block * block, i % block / n_zeta, i % n_zeta);
        let mut near = Vec::new();
        if o > 0 {
            near.push(rates[base + (o - 1) * n_zeta + z]);
        }
        if o + 1 < n_omega {
            near.push(rates[base + (o + 1) * n_zeta + z]);
        }
        if z > 0 {
            near.push(rates[base + o * n_zeta + z - 1]);
        }
        if z + 1 < n_zeta {
            near.push(rates[base + o * n_zeta + z + 1]);
        }
        t.neighbours = match near.len() {
            0 => t.success_rate,
            k => near.iter().sum::<f64>() / k as f64,
        };
    }
}

/// The index of the best setting: the highest success rate, then the best
/// neighbours, then the lowest median settle error, then the first in the
/// grid.
fn choose(tried: &[Tried]) -> usize {
    let key = |t: &Tried| (t.success_rate, t.neighbours, -t.median_settle_error);
    let mut best = 0;
    for (i, t) in tried.iter().enumerate().skip(1) {
        if key(t).partial_cmp(&key(&tried[best])) == Some(std::cmp::Ordering::Greater) {
            best = i;
        }
    }
    best
}

/// Keeps `auto` as `control.auto` in the run's config.yaml, editing the
/// text so that its comments stay: the `auto:` block of the `control:`
/// section is replaced (or added; a config without a `control:` section
/// gets the paper's with `auto` in it). The result is loaded back and must
/// equal the old config but for `control.auto`, else nothing is written.
pub fn write_auto(run: &RunDir, auto: &AutoSettings) -> Result<()> {
    let path = run.config();
    let old = run.load_config()?;
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let new_text = with_auto(&text, &old, auto)?;
    let (new, file) = load_beside(&path, &new_text)?;
    let mut expected = old.clone();
    let mut control = old.control_settings()?;
    control.auto = Some(auto.clone());
    expected.control = Some(control);
    if new != expected {
        return Err(Error::Config {
            path: path.display().to_string(),
            why: "editing control.auto into it would change other keys (an unusual layout); left as it was: add the auto block by hand".into(),
        });
    }
    file.persist(&path).map_err(|e| Error::io(&path, e.error))?;
    Ok(())
}

/// `text` loaded as a config from a temporary file beside `path` (so that
/// `extends` and old keys read as they would there), and that file, to be
/// renamed over `path` or dropped.
fn load_beside(path: &std::path::Path, text: &str) -> Result<(Config, tempfile::NamedTempFile)> {
    use std::io::Write as _;
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let mut file = tempfile::Builder::new()
        .prefix(".config-")
        .suffix(".yaml")
        .tempfile_in(dir)
        .map_err(|e| Error::io(dir, e))?;
    file.write_all(text.as_bytes())
        .and_then(|_| file.flush())
        .map_err(|e| Error::io(file.path(), e))?;
    let cfg = Config::load(file.path(), &[]).map_err(|e| Error::Config {
        path: path.display().to_string(),
        why: format!("the edited config does not load ({e}); left as it was"),
    })?;
    Ok((cfg, file))
}

/// `text` with its `control.auto` block replaced by `auto` (see [`write_auto`]).
fn with_auto(text: &str, cfg: &Config, auto: &AutoSettings) -> Result<String> {
    let block = format!("  auto:\n{}", indent(&to_yaml(auto)?, 4));
    let lines: Vec<&str> = text.lines().collect();
    let top_level = |l: &str| !l.is_empty() && !l.starts_with(' ') && !l.starts_with('\t');
    let Some(start) = lines.iter().position(|l| l.starts_with("control:")) else {
        let mut control = cfg.control_settings()?;
        control.auto = Some(auto.clone());
        let mut out = text.trim_end().to_string();
        out.push_str(&format!("\ncontrol:\n{}", indent(&to_yaml(&control)?, 2)));
        return Ok(out);
    };
    let end = (start + 1..lines.len())
        .find(|&i| top_level(lines[i]))
        .unwrap_or(lines.len());
    let auto_at = (start + 1..end).find(|&i| lines[i].starts_with("  auto:"));
    let (cut_from, cut_to) = match auto_at {
        Some(a) => {
            let to = (a + 1..end)
                .find(|&i| !lines[i].starts_with("   "))
                .unwrap_or(end);
            (a, to)
        }
        None => {
            // Before the blank lines that close the section.
            let mut at = end;
            while at > start + 1 && lines[at - 1].trim().is_empty() {
                at -= 1;
            }
            (at, at)
        }
    };
    let mut out: Vec<String> = lines[..cut_from].iter().map(|l| l.to_string()).collect();
    let mut block: Vec<String> = block.lines().map(str::to_string).collect();
    // The old `auto:` line's own comment stays with the block.
    if let Some(a) = auto_at {
        if lines[a]["  auto:".len()..].trim_start().starts_with('#') {
            block[0] = lines[a].to_string();
        }
    }
    out.extend(block);
    out.extend(lines[cut_to..].iter().map(|l| l.to_string()));
    Ok(out.join("\n") + "\n")
}

fn indent(text: &str, by: usize) -> String {
    let pad = " ".repeat(by);
    text.lines().map(|l| format!("{pad}{l}\n")).collect()
}

/// `v` as YAML text, a failure named as the config key it was for.
fn to_yaml<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_yaml::to_string(v).map_err(|e| Error::Config {
        path: "control.auto".into(),
        why: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tried(rate: f64, settle: f64) -> Tried {
        Tried {
            omega: 1.0,
            zeta: 1.0,
            filter: None,
            mass_at: MassAt::Goal,
            success_rate: rate,
            neighbours: 0.0,
            median_settle_error: settle,
        }
    }

    #[test]
    fn the_choice_breaks_ties_by_the_neighbours_then_the_settle_error() {
        // One filter, 3 omegas x 2 zetas, row-major by omega.
        let rates = [0.2, 0.9, 0.9, 0.5, 0.9, 0.9];
        let mut t: Vec<Tried> = rates.iter().map(|&r| tried(r, 0.1)).collect();
        fill_neighbours(&mut t, 3, 2);
        // Setting 1 (o0, z1): neighbours 0 (0.2) and 3 (0.5).
        assert!((t[1].neighbours - 0.35).abs() < 1e-12);
        // Setting 5 (o2, z1): neighbours 3 (0.5) and 4 (0.9).
        assert!((t[5].neighbours - 0.7).abs() < 1e-12);
        // Setting 2 (o1, z0): 0 (0.2), 4 (0.9), 3 (0.5).
        assert!((t[2].neighbours - 1.6 / 3.0).abs() < 1e-12);
        // Setting 4 (o2, z0): 2 (0.9), 5 (0.9): the best neighbourhood.
        assert_eq!(choose(&t), 4);
        // Equal neighbourhoods: the lower settle error.
        let mut u: Vec<Tried> = [0.5, 0.5].iter().map(|&r| tried(r, 0.2)).collect();
        u[1].median_settle_error = 0.1;
        fill_neighbours(&mut u, 2, 1);
        assert_eq!(choose(&u), 1);
        // A second filter's block is its own grid.
        let mut w: Vec<Tried> = [0.1, 0.1, 0.8, 0.8]
            .iter()
            .map(|&r| tried(r, 0.1))
            .collect();
        fill_neighbours(&mut w, 2, 1);
        assert_eq!(w[2].neighbours, 0.8);
        assert_eq!(w[1].neighbours, 0.1);
    }

    #[test]
    fn the_median_puts_a_non_finite_error_last() {
        assert_eq!(median([3.0, f64::NAN, 1.0].into_iter()), 3.0);
        assert_eq!(median([4.0, 1.0, 2.0, 3.0].into_iter()), 2.5);
    }

    fn auto(omega: f64) -> AutoSettings {
        AutoSettings {
            omega,
            zeta: 0.9,
            filter: Some(FilterConfig {
                alpha: 0.6,
                beta: 0.3,
                predict: crate::run::config::FilterPrediction::Learned,
            }),
            mass_at: MassAt::State,
            note: "a test: \"quoted\", with: colons".into(),
        }
    }

    /// `with_auto` of a committed config: the result loads as the old
    /// config with `control.auto` set, and keeps every comment line.
    fn edit(path: &str, omega: f64) -> String {
        let text = std::fs::read_to_string(path).unwrap();
        let cfg = Config::load(std::path::Path::new(path), &[]).unwrap();
        let new = with_auto(&text, &cfg, &auto(omega)).unwrap();
        let (loaded, _) = load_beside(std::path::Path::new(path), &new).unwrap();
        let mut expected = cfg.clone();
        let mut control = cfg.control_settings().unwrap();
        control.auto = Some(auto(omega));
        expected.control = Some(control);
        assert_eq!(loaded, expected, "{new}");
        for l in text.lines().filter(|l| l.trim_start().starts_with('#')) {
            assert!(new.contains(l), "lost the comment {l:?}");
        }
        new
    }

    #[test]
    fn the_auto_block_is_replaced_or_added_and_nothing_else_changes() {
        // An auto block already there (the cartpole's): replaced, once.
        let new = edit("pretrained/cartpole/config.yaml", 4.5);
        assert_eq!(new.matches("\n  auto:").count(), 1, "{new}");
        assert!(
            new.contains("\n  auto:                 # --gains auto for this model"),
            "the auto line's comment stays: {new}"
        );
        // None yet (the pendulum's): added to its control section.
        let new = edit("pretrained/pendulum/config.yaml", 3.0);
        assert_eq!(new.matches("\n  auto:").count(), 1, "{new}");
        // A run config without a control section (the paper's defaults):
        // the section is written out with the auto block in it.
        let dir = tempfile::tempdir().unwrap();
        let cfg = Config::load(std::path::Path::new("configs/pendulum/cavae.yaml"), &[]).unwrap();
        let mut plain = cfg.clone();
        plain.control = None;
        let path = dir.path().join("config.yaml");
        std::fs::write(&path, serde_yaml::to_string(&plain).unwrap()).unwrap();
        edit(path.to_str().unwrap(), 2.0);
    }
}
