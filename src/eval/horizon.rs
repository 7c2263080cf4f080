//! How far a model predicts: the valid prediction time (VPT) of long RK4
//! rollouts from two test frames, against the simulator's continuation of
//! the same true state (the stored trajectories are too short for it).
//!
//! VPT counts the predicted steps before the per-pixel MSE of a frame first
//! exceeds epsilon, epsilon being what the mean training frame scores
//! against the training frames: a prediction past it is no better than one
//! that learned nothing about where things are (docs/training.md). A
//! rollout is judged only while its true frame shows something: once the
//! truth is blank (a cart driven out of the view) an empty prediction would
//! score zero without predicting anything, so the rollout ends there.
use crate::data::{true_frames, DataSet};
use crate::error::Result;
use crate::model::integrate::Integrator;
use crate::model::CaVae;
use crate::run::config::HorizonConfig;
use crate::sim::{FrameRenderer, Simulator};
use burn::tensor::{Device, Tensor, TensorData};

/// The per-pixel MSE steps at which [`HorizonStats::mse_at`] is reported.
pub const HORIZONS: [usize; 3] = [10, 30, 60];

/// VPT and the error at fixed horizons over a set of rollouts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HorizonStats {
    /// The constant control of these rollouts (empty: all controls together).
    pub control: Vec<f64>,
    /// Rollouts.
    pub rollouts: usize,
    /// Mean VPT in steps.
    pub vpt_mean: f64,
    /// Median VPT in steps.
    pub vpt_median: f64,
    /// 10th and 90th percentile of the VPT in steps.
    pub vpt_p10: f64,
    /// 90th percentile.
    pub vpt_p90: f64,
    /// Rollouts ended early because their true frame went blank.
    #[serde(default)]
    pub left_view: usize,
    /// Median per-pixel MSE at each step of [`HORIZONS`] over the rollouts
    /// still judged there (step, MSE); the median, so that one diverged
    /// rollout (its error non-finite) does not stand for all.
    pub mse_at: Vec<(usize, f64)>,
}

/// Where the long rollouts start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// The encoder's state of the first two frames: the VPT's definition.
    #[default]
    Frames,
    /// The true coordinates of the first two frames, mapped through the
    /// coordinate fits, in place of the encoder's (the velocity the same
    /// two-frame difference): how far the learned dynamics alone predict.
    TrueCoordinates,
}

/// The latent state [e(q0), qdot0] of a rollout from the true states of
/// its first two frames.
pub type StartMap<'a> = &'a dyn Fn(&[f64], &[f64]) -> Vec<f32>;

/// Where the rollouts of [`horizon`] start: [`StartKind`] with the map
/// the true start needs.
#[derive(Clone, Copy)]
pub enum Start<'a> {
    /// See [`StartKind::Frames`].
    Frames,
    /// See [`StartKind::TrueCoordinates`]; eval's map is
    /// [`super::fits::true_start_state`] with the run's fits.
    TrueCoordinates(StartMap<'a>),
}

/// What `eval` reports about long rollouts (RUN/eval.json `horizon`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HorizonReport {
    /// Where the rollouts start (`frames` in an eval.json from before this
    /// field).
    #[serde(default)]
    pub start: StartKind,
    /// Steps of every rollout.
    pub steps: usize,
    /// Seconds a step.
    pub dt: f64,
    /// The per-pixel MSE threshold: the mean training frame against the
    /// training frames.
    pub epsilon: f64,
    /// Integrator of the rollouts.
    pub integrator: Integrator,
    /// Every rollout together.
    pub all: HorizonStats,
    /// The rollouts whose truth stays in view for every step (None when
    /// none leaves it, as `all` is then the same). A rollout cut short
    /// where the truth left the view counts in `all` with the steps it had,
    /// which caps the VPT of every model alike: this one compares with a
    /// system whose truth never leaves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_view: Option<HorizonStats>,
    /// One entry per constant control of the test split.
    pub by_control: Vec<HorizonStats>,
}

impl HorizonReport {
    /// The lines `lagvae eval` prints about it.
    pub fn to_markdown_lines(&self) -> Vec<String> {
        let stats = |s: &HorizonStats| {
            let at: Vec<String> = s
                .mse_at
                .iter()
                .map(|(h, e)| format!("{h}: {:.3}", e * 1e3))
                .collect();
            let left = match s.left_view {
                0 => String::new(),
                k => format!(", {k} ended where the truth left the view"),
            };
            format!(
                "median {:.1}, mean {:.1}, 10-90 % {:.0}-{:.0} of {} steps ({} rollouts{left}); MSE x 1e-3 at step {}",
                s.vpt_median,
                s.vpt_mean,
                s.vpt_p10,
                s.vpt_p90,
                self.steps,
                s.rollouts,
                at.join(", ")
            )
        };
        let from = match self.start {
            StartKind::Frames => "",
            StartKind::TrueCoordinates => " from the true coordinates of the first two frames",
        };
        let mut out = vec![format!(
            "valid prediction time{from} ({:?}, {} s a step; steps before a frame's per-pixel MSE first exceeds the mean training frame's, {:.3}e-3): {}",
            self.integrator,
            self.dt,
            self.epsilon * 1e3,
            stats(&self.all)
        )];
        if let Some(s) = &self.in_view {
            out.push(format!(
                "  the truth in view for all {} steps: {}",
                self.steps,
                stats(s)
            ));
        }
        for s in &self.by_control {
            let u: Vec<String> = s.control.iter().map(|x| format!("{x:+}")).collect();
            out.push(format!("  u = [{}]: {}", u.join(", "), stats(s)));
        }
        out
    }
}

/// The steps before the first of steps 1..=n whose error exceeds `epsilon`
/// (n if none does). Step 0 is the encoded first frame, not a prediction.
/// A non-finite error counts as exceeding it.
pub fn valid_steps(mse_per_step: &[f64], epsilon: f64) -> usize {
    mse_per_step
        .iter()
        .skip(1)
        .take_while(|&&e| e <= epsilon)
        .count()
}

/// The q-quantile of sorted values, linearly interpolated.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
}

/// Statistics of rollouts' per-step errors, each over the steps it is
/// judged (shorter than `steps + 1` where its truth went blank).
pub fn horizon_stats(
    control: Vec<f64>,
    errors: &[Vec<f64>],
    steps: usize,
    epsilon: f64,
) -> HorizonStats {
    let mut vpt: Vec<f64> = errors
        .iter()
        .map(|e| valid_steps(e, epsilon) as f64)
        .collect();
    vpt.sort_by(f64::total_cmp);
    let n = errors.len();
    let mse_at = HORIZONS
        .iter()
        .filter(|&&h| h <= steps)
        .filter_map(|&h| {
            let mut at: Vec<f64> = errors.iter().filter_map(|e| e.get(h).copied()).collect();
            at.sort_by(f64::total_cmp);
            (!at.is_empty()).then(|| (h, quantile(&at, 0.5)))
        })
        .collect();
    HorizonStats {
        control,
        rollouts: n,
        vpt_mean: vpt.iter().sum::<f64>() / n.max(1) as f64,
        vpt_median: quantile(&vpt, 0.5),
        vpt_p10: quantile(&vpt, 0.1),
        vpt_p90: quantile(&vpt, 0.9),
        left_view: errors.iter().filter(|e| e.len() <= steps).count(),
        mse_at,
    }
}

/// [`HorizonReport::in_view`] of every rollout's per-step errors.
fn in_view(errors: &[Vec<f64>], steps: usize, epsilon: f64) -> Option<HorizonStats> {
    let kept: Vec<Vec<f64>> = errors.iter().filter(|e| e.len() > steps).cloned().collect();
    (kept.len() < errors.len()).then(|| horizon_stats(Vec::new(), &kept, steps, epsilon))
}

/// Rollouts decoded at once (each is steps + 1 frames).
const CHUNK: usize = 32;

/// Per-pixel MSE of every step of `steps`-step rollouts from the first two
/// frames of test trajectories `trajs` under control index `control`, each
/// up to (not including) its first blank true frame.
fn rollout_errors(
    model: &CaVae,
    method: Integrator,
    test: &DataSet,
    (control, trajs): (usize, &[usize]),
    (steps, start): (usize, Start),
    (sim, renderer): (&mut Simulator, &mut FrameRenderer),
    device: &Device,
) -> Result<Vec<Vec<f64>>> {
    let spec = test.spec();
    let px = spec.image.len();
    let hw = (spec.image.height * spec.image.width) as f64;
    let mut out = Vec::with_capacity(trajs.len());
    for chunk in trajs.chunks(CHUNK) {
        let b = chunk.len();
        // Per trajectory: its true states and frames.
        let (states, truth): (Vec<_>, Vec<_>) = chunk
            .iter()
            .map(|&n| true_frames(test, (n, control), steps, (sim, renderer)))
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .unzip();
        let first = |t: usize| {
            let v: Vec<f32> = truth
                .iter()
                .flat_map(|f| f[t].iter().map(|&x| x as f32 / 255.0))
                .collect();
            Tensor::<2>::from_data(TensorData::new(v, [b, px]), device)
        };
        let u: Vec<f32> = (0..b)
            .flat_map(|_| test.control(control).to_vec())
            .collect();
        let ut = Tensor::<2>::from_data(TensorData::new(u, [b, spec.control_dim()]), device);
        let z0 = match start {
            Start::Frames => {
                model
                    .initial_state::<rand_chacha::ChaCha8Rng>(first(0), first(1), &ut, None)
                    .0
            }
            Start::TrueCoordinates(map) => {
                let z: Vec<f32> = states.iter().flat_map(|s| map(&s[0], &s[1])).collect();
                let width = z.len() / b;
                model.start_state(
                    Tensor::<2>::from_data(TensorData::new(z, [b, width]), device),
                    &ut,
                )
            }
        };
        // [(steps + 1) * b, px], step-major.
        let pred: Vec<f32> = model
            .decode(Tensor::cat(model.rollout(z0, ut, steps, method), 0))
            .try_into_vec_as::<f32>()
            .expect("float tensor");
        for (i, frames) in truth.iter().enumerate() {
            let judged = frames
                .iter()
                .position(|f| f.iter().all(|&x| x == 0))
                .unwrap_or(steps + 1);
            let errors = (0..judged)
                .map(|t| {
                    let p = &pred[(t * b + i) * px..(t * b + i + 1) * px];
                    let sq: f64 = frames[t]
                        .iter()
                        .zip(p)
                        .map(|(&a, &q)| (a as f64 / 255.0 - q as f64).powi(2))
                        .sum();
                    sq / hw
                })
                .collect();
            out.push(errors);
        }
    }
    Ok(out)
}

/// The [`HorizonReport`] of a model on the first `cfg.trajectories` test
/// trajectories under every control of the test split, with threshold
/// `epsilon` (see the module doc), the rollouts starting as `start` says.
pub fn horizon(
    model: &CaVae,
    (method, start): (Integrator, Start),
    test: &DataSet,
    (cfg, epsilon): (HorizonConfig, f64),
    device: &Device,
) -> Result<HorizonReport> {
    let spec = test.spec();
    let mut sim = Simulator::new(spec)?;
    let mut renderer = FrameRenderer::new(&sim)?;
    let k = match cfg.trajectories {
        0 => test.n_traj,
        k => k.min(test.n_traj),
    };
    let trajs: Vec<usize> = (0..k).collect();
    let mut all = Vec::new();
    let mut by_control = Vec::new();
    for c in 0..test.n_controls {
        let errors = rollout_errors(
            model,
            method,
            test,
            (c, &trajs),
            (cfg.steps, start),
            (&mut sim, &mut renderer),
            device,
        )?;
        let u = test.control(c).iter().map(|&x| x as f64).collect();
        by_control.push(horizon_stats(u, &errors, cfg.steps, epsilon));
        all.extend(errors);
    }
    Ok(HorizonReport {
        start: match start {
            Start::Frames => StartKind::Frames,
            Start::TrueCoordinates(_) => StartKind::TrueCoordinates,
        },
        steps: cfg.steps,
        dt: test.meta.dt,
        epsilon,
        integrator: method,
        in_view: in_view(&all, cfg.steps, epsilon),
        all: horizon_stats(Vec::new(), &all, cfg.steps, epsilon),
        by_control,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_valid_steps_end_at_the_first_error_over_epsilon() {
        // Step 0 (the encoded frame) does not count, even when it is bad.
        assert_eq!(valid_steps(&[9.0, 0.1, 0.2, 0.5, 0.1], 0.3), 2);
        assert_eq!(valid_steps(&[0.0, 0.1, 0.3], 0.3), 2);
        assert_eq!(valid_steps(&[0.0, 0.4, 0.1], 0.3), 0);
        assert_eq!(valid_steps(&[0.0, 0.1, f64::NAN, 0.1], 0.3), 1);
        assert_eq!(valid_steps(&[0.0], 0.3), 0);
    }

    #[test]
    fn the_stats_are_means_medians_and_percentiles_of_the_steps() {
        // Four rollouts of 2 steps: VPT 2, 0, 1, 2.
        let e = vec![
            vec![0.0, 0.1, 0.1],
            vec![0.0, 0.9, 0.1],
            vec![0.0, 0.1, 0.9],
            vec![0.0, 0.2, 0.2],
        ];
        let s = horizon_stats(vec![1.0], &e, 2, 0.5);
        assert_eq!(s.rollouts, 4);
        assert_eq!(s.left_view, 0);
        assert_eq!(s.vpt_mean, 1.25);
        assert_eq!(s.vpt_median, 1.5);
        // Sorted 0 1 2 2: the 10th percentile at 0.3 between 0 and 1.
        assert!((s.vpt_p10 - 0.3).abs() < 1e-12);
        assert_eq!(s.vpt_p90, 2.0);
        // No horizon of HORIZONS within 2 steps.
        assert!(s.mse_at.is_empty());
    }

    #[test]
    fn a_rollout_whose_truth_went_blank_is_judged_up_to_there() {
        // 12 steps; the second rollout's truth blank from step 11 on, the
        // third from step 3: their VPT ends there, the MSE at step 10 is
        // over those still in view.
        let good = vec![0.01; 13];
        let e = vec![good.clone(), good[..11].to_vec(), good[..3].to_vec()];
        let s = horizon_stats(Vec::new(), &e, 12, 0.5);
        assert_eq!(s.left_view, 2);
        assert_eq!(s.vpt_median, 10.0);
        assert!((s.vpt_p90 - 11.6).abs() < 1e-12);
        assert_eq!(s.mse_at, vec![(10, 0.01)]);
        // In view: the one whole rollout alone; none when all stay.
        let v = in_view(&e, 12, 0.5).unwrap();
        assert_eq!((v.rollouts, v.left_view, v.vpt_median), (1, 0, 12.0));
        assert_eq!(in_view(&e[..1], 12, 0.5), None);
    }
}
