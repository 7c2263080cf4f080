//! Data-set generation: sample initial conditions (the reference's
//! distributions and rejection rules), simulate them under every constant
//! control, render every frame, split into train and test.
//!
//! The output depends only on the options and the seed, never on the number of
//! workers or their timing: candidate k draws from its own random stream,
//! candidates are accepted in index order, and workers fill disjoint slices of
//! one buffer.
use crate::data::store::{DataMeta, DataSet};
use crate::error::{Error, Result};
use crate::sim::{FrameRenderer, Simulator};
use crate::system::{frame_time, SystemKind, SystemSpec, DT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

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

/// Runs `f` on the items of a shared queue with `workers` threads, each with
/// its own context made once by `init` (a simulator, a renderer). Threads pull
/// the next item when done with the last, so a slow core never holds the
/// others back. `f` returns `false` to stop everyone; the first error stops
/// everyone and is returned.
fn work_queue<I, C>(
    workers: usize,
    items: I,
    init: impl Fn() -> Result<C> + Sync,
    f: impl Fn(&mut C, I::Item) -> Result<bool> + Sync,
) -> Result<()>
where
    I: Iterator + Send,
    I::Item: Send,
{
    let queue = Mutex::new(items);
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers.max(1))
            .map(|_| {
                let (queue, stop, init, f) = (&queue, &stop, &init, &f);
                s.spawn(move || -> Result<()> {
                    let run = || -> Result<()> {
                        let mut ctx = init()?;
                        while !stop.load(Ordering::Relaxed) {
                            let Some(item) = queue.lock().expect("queue lock").next() else {
                                break;
                            };
                            if !f(&mut ctx, item)? {
                                stop.store(true, Ordering::Relaxed);
                            }
                        }
                        Ok(())
                    };
                    let r = run();
                    if r.is_err() {
                        stop.store(true, Ordering::Relaxed);
                    }
                    r
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("data-set worker panicked"))
            .collect::<Result<Vec<()>>>()
            .map(|_| ())
    })
}

/// Accepted initial conditions with their trajectories under every control:
/// `[n][u][t]` states.
type Accepted = Vec<Vec<Vec<Vec<f64>>>>;

/// Candidates evaluated so far, and the accepted ones among the contiguous
/// prefix 0..frontier (the only ones that may be used: that keeps the choice
/// independent of which thread finished first).
struct Sampled {
    results: BTreeMap<u64, Option<Vec<Vec<Vec<f64>>>>>,
    frontier: u64,
    accepted: usize,
    /// Index just past the last accepted candidate kept.
    drawn: u64,
}

/// The first `opts.trajectories` accepted candidates, and how many were drawn.
fn sample_trajectories(opts: &GenerateOptions, controls: &[Vec<f64>]) -> Result<(Accepted, u64)> {
    let spec = opts.system.spec();
    let need = opts.trajectories;
    let max_candidates = 1000 * need as u64 + 10_000;
    let norm = |u: &[f64]| u.iter().map(|x| x * x).sum::<f64>();
    let mut by_strength: Vec<usize> = (0..controls.len()).collect();
    by_strength.sort_by(|&a, &b| norm(&controls[b]).total_cmp(&norm(&controls[a])));
    let state = Mutex::new(Sampled {
        results: BTreeMap::new(),
        frontier: 0,
        accepted: 0,
        drawn: 0,
    });
    work_queue(
        opts.workers,
        0..max_candidates,
        || Simulator::new(spec),
        |sim, k| {
            let s0 = candidate_state(spec, opts.seed, k);
            let mut per_u = Some(vec![Vec::new(); controls.len()]);
            // The same initial condition serves every control, so it must
            // pass the rules under all of them; the strongest pushes break
            // them first, so try those first (same outcome, sooner).
            for &ui in &by_strength {
                match sim.rollout_while(&s0, &controls[ui], opts.frames, |s| spec.accepts_state(s))
                {
                    Ok(Some(traj)) => per_u.as_mut().expect("still accepted")[ui] = traj,
                    Ok(None) | Err(Error::Mujoco(_)) => {
                        per_u = None;
                        break;
                    }
                    Err(e) => return Err(e),
                }
            }
            let mut st = state.lock().expect("sample lock");
            st.results.insert(k, per_u);
            while st.accepted < need {
                let f = st.frontier;
                match st.results.get(&f) {
                    None => break,
                    Some(r) => {
                        if r.is_some() {
                            st.accepted += 1;
                            st.drawn = f + 1;
                        }
                        st.frontier += 1;
                    }
                }
            }
            Ok(st.accepted < need)
        },
    )?;
    let st = state.into_inner().expect("sample lock");
    if st.accepted < need {
        return Err(Error::invalid(
            "initial conditions",
            format!(
                "only {} of {max_candidates} candidates passed the rejection rules of {}",
                st.accepted, spec.name
            ),
        ));
    }
    let accepted: Accepted = st
        .results
        .into_iter()
        .take_while(|(k, _)| *k < st.drawn)
        .filter_map(|(_, r)| r)
        .collect();
    debug_assert_eq!(accepted.len(), need);
    Ok((accepted, st.drawn))
}

/// The two splits and how they were made.
#[derive(Debug)]
pub struct Generated {
    /// Training split.
    pub train: DataSet,
    /// Test split (other initial conditions).
    pub test: DataSet,
    /// Initial conditions drawn to find the accepted ones.
    pub candidates: u64,
    /// Wall time of sampling and simulating, seconds.
    pub sample_seconds: f64,
    /// Wall time of rendering, seconds.
    pub render_seconds: f64,
}

/// Generates the train and test splits. `progress` is called with the number
/// of frames rendered since its last call.
pub fn generate(opts: &GenerateOptions, progress: &(dyn Fn(u64) + Sync)) -> Result<Generated> {
    opts.validate()?;
    let spec = opts.system.spec();
    let controls = opts.controls();
    let (n_train, n_test) = opts.split_sizes()?;
    let t0 = std::time::Instant::now();
    let (accepted, candidates) = sample_trajectories(opts, &controls)?;
    let sample_seconds = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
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
    // Small batches of trajectories, handed out as workers free up; each
    // batch is a disjoint slice of the one image buffer.
    const BATCH: usize = 8;
    let batches = images.chunks_mut(BATCH * traj_len).zip(jobs.chunks(BATCH));
    let zero = vec![0.0; spec.control_dim()];
    work_queue(
        opts.workers,
        batches,
        || {
            let sim = Simulator::new(spec)?;
            let renderer = FrameRenderer::new(&sim)?;
            Ok((sim, renderer))
        },
        |(sim, renderer), (buf, batch)| {
            for (traj_buf, &(u, n)) in buf.chunks_mut(traj_len).zip(batch) {
                for (frame, state) in traj_buf.chunks_mut(frame_len).zip(&accepted[n][u]) {
                    sim.set(state, &zero)?;
                    renderer.render_into(sim, frame)?;
                }
                progress(t as u64);
            }
            Ok(true)
        },
    )?;
    let render_seconds = t1.elapsed().as_secs_f64();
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
    Ok(Generated {
        train: make("train", splits[0], images),
        test: make("test", splits[1], test_images),
        candidates,
        sample_seconds,
        render_seconds,
    })
}

/// Total frames `generate` will render with these options.
pub fn total_frames(opts: &GenerateOptions) -> u64 {
    (opts.trajectories * opts.frames * opts.controls().len()) as u64
}

/// A trajectory's states and its rendered frames.
pub type StatesAndFrames = (Vec<Vec<f64>>, Vec<Vec<u8>>);

/// The true states and frames of trajectory `which = (traj, control)` of
/// `ds` over `steps` steps: its stored initial state continued by the
/// simulator (the data keeps only 20 frames).
pub fn true_frames(
    ds: &DataSet,
    (traj, control): (usize, usize),
    steps: usize,
    (sim, renderer): (&mut Simulator, &mut FrameRenderer),
) -> Result<StatesAndFrames> {
    let s0: Vec<f64> = ds
        .state(control, traj, 0)
        .iter()
        .map(|&x| x as f64)
        .collect();
    let u: Vec<f64> = ds.control(control).iter().map(|&x| x as f64).collect();
    let states = sim.rollout(&s0, &u, steps + 1)?;
    let frames = states
        .iter()
        .map(|s| renderer.render_state(sim, s))
        .collect::<Result<_>>()?;
    Ok((states, frames))
}
