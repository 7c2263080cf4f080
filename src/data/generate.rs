//! Data-set generation: sample initial conditions (the reference's
//! distributions and rejection rules), simulate them under every constant
//! control, render every frame, split into train and test.
//!
//! The output depends only on the options and the seed, never on the number of
//! workers: candidate k draws from its own random stream, candidates are
//! accepted in index order, and workers fill disjoint slices of one buffer.
use crate::data::store::{DataMeta, DataSet};
use crate::error::{Error, Result};
use crate::sim::{FrameRenderer, Simulator};
use crate::system::{frame_time, SystemKind, SystemSpec, DT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Version string stored in every data set's metadata.
pub const GENERATOR: &str = concat!("lagvae ", env!("CARGO_PKG_VERSION"));

/// What to generate.
#[derive(Debug, Clone)]
pub struct GenerateOptions {
    /// Which system.
    pub system: SystemKind,
    /// Initial conditions in all (train + test), each run under every control.
    pub trajectories: usize,
    /// Frames per trajectory (the first is the initial state).
    pub frames: usize,
    /// Seed of the initial conditions.
    pub seed: u64,
    /// Share of the initial conditions held out for testing.
    pub test_fraction: f64,
    /// Worker threads, each with its own simulator and renderer.
    pub workers: usize,
    /// Constant controls; the paper's set when `None`.
    pub controls: Option<Vec<Vec<f64>>>,
}

impl GenerateOptions {
    /// The paper's defaults for `system`: 512 initial conditions, 20 frames,
    /// half train half test, the paper's control set, all cores.
    pub fn paper(system: SystemKind) -> Self {
        Self {
            system,
            trajectories: 512,
            frames: 20,
            seed: 0,
            test_fraction: 0.5,
            workers: default_workers(),
            controls: None,
        }
    }

    fn controls(&self) -> Vec<Vec<f64>> {
        self.controls.clone().unwrap_or_else(|| {
            self.system
                .spec()
                .control_set
                .iter()
                .map(|u| u.to_vec())
                .collect()
        })
    }

    /// Trajectories per split (train, test).
    pub fn split_sizes(&self) -> Result<(usize, usize)> {
        let f = self.test_fraction;
        if !(f.is_finite() && f > 0.0 && f < 1.0) {
            return Err(Error::invalid(
                "--test-fraction",
                format!("{f} is not strictly between 0 and 1"),
            ));
        }
        let n_test = (self.trajectories as f64 * f).round() as usize;
        let n_train = self.trajectories.saturating_sub(n_test);
        if n_train == 0 || n_test == 0 {
            return Err(Error::invalid(
                "--trajectories",
                format!(
                    "{} trajectories with test fraction {f} leave a split empty ({n_train} train, {n_test} test)",
                    self.trajectories
                ),
            ));
        }
        Ok((n_train, n_test))
    }

    fn validate(&self) -> Result<()> {
        if self.trajectories == 0 {
            return Err(Error::invalid("--trajectories", "must be at least 1"));
        }
        if self.frames < 2 {
            return Err(Error::invalid(
                "--steps",
                format!("{} frames: need at least 2", self.frames),
            ));
        }
        if self.workers == 0 {
            return Err(Error::invalid("--workers", "must be at least 1"));
        }
        self.split_sizes()?;
        let spec = self.system.spec();
        let controls = self.controls();
        if controls.is_empty() {
            return Err(Error::invalid("controls", "the control set is empty"));
        }
        for u in &controls {
            spec.check_control("control", u)?;
        }
        Ok(())
    }
}

/// Available cores (at least 1).
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Candidate initial state k of the stream `seed`.
pub fn candidate_state(spec: &SystemSpec, seed: u64, k: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k);
    spec.initial_ranges
        .iter()
        .map(|&(lo, hi)| rng.random_range(lo..hi))
        .collect()
}

/// Runs `f` on `items` split into `workers` contiguous chunks, one thread
/// each, with a per-thread context made by `init`; results keep their order.
fn par_chunks<T: Sync, R: Send, C>(
    items: &[T],
    workers: usize,
    init: impl Fn() -> Result<C> + Sync,
    f: impl Fn(&mut C, &T) -> Result<R> + Sync,
) -> Result<Vec<R>> {
    let chunk = items.len().div_ceil(workers.max(1)).max(1);
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .chunks(chunk)
            .map(|part| {
                let (init, f) = (&init, &f);
                s.spawn(move || -> Result<Vec<R>> {
                    let mut ctx = init()?;
                    part.iter().map(|it| f(&mut ctx, it)).collect()
                })
            })
            .collect();
        let mut out = Vec::with_capacity(items.len());
        for h in handles {
            out.extend(h.join().expect("data-set worker panicked")?);
        }
        Ok(out)
    })
}

/// Accepted initial conditions with their trajectories under every control:
/// `[n][u][t]` states.
type Accepted = Vec<Vec<Vec<Vec<f64>>>>;

fn sample_trajectories(opts: &GenerateOptions, controls: &[Vec<f64>]) -> Result<Accepted> {
    let spec = opts.system.spec();
    let need = opts.trajectories;
    let round = (16 * opts.workers).max(64);
    let max_candidates = 1000 * need as u64 + 10_000;
    let mut accepted = Vec::with_capacity(need);
    let mut next = 0u64;
    while accepted.len() < need {
        if next >= max_candidates {
            return Err(Error::invalid(
                "initial conditions",
                format!(
                    "only {} of {next} candidates passed the rejection rules of {}",
                    accepted.len(),
                    spec.name
                ),
            ));
        }
        let ks: Vec<u64> = (next..next + round as u64).collect();
        next += round as u64;
        let results = par_chunks(
            &ks,
            opts.workers,
            || Simulator::new(spec),
            |sim, &k| -> Result<Option<Vec<Vec<Vec<f64>>>>> {
                let s0 = candidate_state(spec, opts.seed, k);
                let mut per_u = Vec::with_capacity(controls.len());
                for u in controls {
                    let traj = match sim.rollout(&s0, u, opts.frames) {
                        Ok(t) => t,
                        Err(Error::Mujoco(_)) => return Ok(None),
                        Err(e) => return Err(e),
                    };
                    // The same initial condition serves every control, so
                    // it must pass the rules under all of them.
                    if !spec.accepts(&traj) {
                        return Ok(None);
                    }
                    per_u.push(traj);
                }
                Ok(Some(per_u))
            },
        )?;
        accepted.extend(results.into_iter().flatten().take(need - accepted.len()));
    }
    Ok(accepted)
}

/// Generates the train and test splits. `progress` is called with the number
/// of frames rendered since its last call.
pub fn generate(
    opts: &GenerateOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(DataSet, DataSet)> {
    opts.validate()?;
    let spec = opts.system.spec();
    let controls = opts.controls();
    let (n_train, n_test) = opts.split_sizes()?;
    let accepted = sample_trajectories(opts, &controls)?;
    let (nu, t) = (controls.len(), opts.frames);
    let frame_len = spec.image.len();

    // Render jobs ordered (split, control, trajectory), so one buffer holds
    // the train images [U, N_train, ...] followed by the test images.
    let splits = [(0, n_train), (n_train, n_train + n_test)];
    let jobs: Vec<(usize, usize)> = splits
        .iter()
        .flat_map(|&(a, b)| (0..nu).flat_map(move |u| (a..b).map(move |n| (u, n))))
        .collect();
    let traj_len = t * frame_len;
    let mut images = vec![0u8; jobs.len() * traj_len];
    let chunk_jobs = jobs.len().div_ceil(opts.workers).max(1);
    std::thread::scope(|s| -> Result<()> {
        let handles: Vec<_> = images
            .chunks_mut(chunk_jobs * traj_len)
            .zip(jobs.chunks(chunk_jobs))
            .map(|(buf, my_jobs)| {
                let accepted = &accepted;
                s.spawn(move || -> Result<()> {
                    let mut sim = Simulator::new(spec)?;
                    let mut renderer = FrameRenderer::new(&sim)?;
                    let zero = vec![0.0; spec.control_dim()];
                    for (traj_buf, &(u, n)) in buf.chunks_mut(traj_len).zip(my_jobs) {
                        for (frame, state) in traj_buf.chunks_mut(frame_len).zip(&accepted[n][u]) {
                            sim.set(state, &zero)?;
                            renderer.render_into(&mut sim, frame)?;
                        }
                        progress(t as u64);
                    }
                    Ok(())
                })
            })
            .collect();
        for h in handles {
            h.join().expect("render worker panicked")?;
        }
        Ok(())
    })?;

    let test_images = images.split_off(nu * n_train * traj_len);
    let controls_f32: Vec<f32> = controls.iter().flatten().map(|&x| x as f32).collect();
    let time: Vec<f32> = (0..t).map(|i| frame_time(i) as f32).collect();
    let make = |split: &str, range: (usize, usize), images: Vec<u8>| {
        let states: Vec<f32> = (0..nu)
            .flat_map(|u| (range.0..range.1).map(move |n| (u, n)))
            .flat_map(|(u, n)| accepted[n][u].iter().flatten().map(|&x| x as f32))
            .collect();
        DataSet {
            system: opts.system,
            meta: DataMeta {
                seed: opts.seed,
                dt: DT,
                generator: GENERATOR.to_string(),
                mjcf_sha256: spec.mjcf_sha256(),
                split: split.to_string(),
            },
            n_controls: nu,
            n_traj: range.1 - range.0,
            n_frames: t,
            images,
            states,
            controls: controls_f32.clone(),
            time: time.clone(),
        }
    };
    Ok((
        make("train", splits[0], images),
        make("test", splits[1], test_images),
    ))
}

/// Total frames `generate` will render with these options.
pub fn total_frames(opts: &GenerateOptions) -> u64 {
    (opts.trajectories * opts.frames * opts.controls().len()) as u64
}
