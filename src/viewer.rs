//! Logging to the rerun viewer, at the edge of the method: the trainer hands
//! its step losses and, after each epoch, its model; this module turns them
//! into rerun entities (loss series, frame strips, learned against true
//! coordinates, the learned V(q), the learned energy along a rollout) and a
//! blueprint that shows them all. The math never sees rerun.
//!
//! Every mode except `off` writes `RUN/run.rrd`; `connect` and `spawn` also
//! stream to a viewer, but only after a TCP probe finds it, so a missing or
//! dead viewer never hangs or slows a run. The file is flushed with a timeout
//! at the end.
use crate::error::{Error, Result};
use crate::model::integrate::Integrator;
use crate::model::CaVae;
use crate::sim::{FrameRenderer, Simulator};
use crate::system::{SystemKind, SystemSpec};
use burn::tensor::{Device, Tensor, TensorData};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The rerun SDK and the archetypes we log, under the names the `rerun`
/// umbrella crate gives them (we depend on its two parts only).
pub mod rerun {
    pub use re_sdk::*;
    pub use re_sdk_types::archetypes::{EncodedImage, Image, LineStrips2D, Scalars};
    pub use re_sdk_types::components::Color;
}

/// The viewer's default gRPC address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:9876";

/// Where rerun data goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RerunMode {
    /// Nowhere.
    Off,
    /// `RUN/run.rrd` only.
    Save,
    /// Start a viewer (`rerun` on PATH), stream to it, and save.
    Spawn,
    /// Stream to a running viewer at host:port, and save.
    Connect(String),
}

impl std::str::FromStr for RerunMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "off" => Ok(Self::Off),
            "save" => Ok(Self::Save),
            "spawn" => Ok(Self::Spawn),
            "connect" => Ok(Self::Connect(DEFAULT_ADDR.into())),
            _ => match s.strip_prefix("connect=") {
                Some(addr) if !addr.is_empty() => Ok(Self::Connect(addr.into())),
                _ => Err(Error::invalid(
                    "--rerun",
                    format!("'{s}' is not off, save, spawn or connect[=HOST:PORT]"),
                )),
            },
        }
    }
}

/// The form `FromStr` reads: `off`, `save`, `spawn`, `connect=HOST:PORT`.
impl std::fmt::Display for RerunMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Off => f.write_str("off"),
            Self::Save => f.write_str("save"),
            Self::Spawn => f.write_str("spawn"),
            Self::Connect(addr) => write!(f, "connect={addr}"),
        }
    }
}

/// Whether something accepts TCP connections at `addr` within `timeout`.
pub fn probe(addr: &str, timeout: Duration) -> bool {
    let addrs: Vec<SocketAddr> = addr
        .to_socket_addrs()
        .map(|a| a.collect())
        .unwrap_or_default();
    addrs
        .iter()
        .any(|a| TcpStream::connect_timeout(a, timeout).is_ok())
}

/// A run's rerun recording (or nothing, when off).
pub struct RunLog {
    rec: Option<rerun::RecordingStream>,
    /// Why streaming to a viewer was skipped, if it was.
    pub note: Option<String>,
}

fn rr_err(e: impl std::fmt::Display) -> Error {
    Error::invalid("--rerun", e.to_string())
}

impl RunLog {
    /// Opens the recording for `mode`, writing `rrd`.
    pub fn open(mode: &RerunMode, rrd: &Path) -> Result<Self> {
        if *mode == RerunMode::Off {
            return Ok(Self {
                rec: None,
                note: None,
            });
        }
        if let Some(dir) = rrd.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let builder = || rerun::RecordingStreamBuilder::new("lagvae");
        let addr = match mode {
            RerunMode::Connect(a) => Some(a.clone()),
            RerunMode::Spawn => Some(spawn_viewer()),
            _ => None,
        };
        let mut note = None;
        let rec = match addr {
            Some(a) if probe(&a, Duration::from_millis(500)) => {
                let uri: rerun::external::re_uri::ProxyUri =
                    format!("rerun+http://{a}/proxy").parse().map_err(rr_err)?;
                let file = rerun::sink::FileSink::new(rrd).map_err(rr_err)?;
                builder()
                    .set_sinks((rerun::sink::GrpcSink::new(uri), file))
                    .map_err(rr_err)?
            }
            Some(a) => {
                note = Some(format!(
                    "no rerun viewer at {a}; logging to {} only",
                    rrd.display()
                ));
                builder().save(rrd).map_err(rr_err)?
            }
            None => builder().save(rrd).map_err(rr_err)?,
        };
        Ok(Self {
            rec: Some(rec),
            note,
        })
    }

    /// Whether anything is recorded.
    pub fn enabled(&self) -> bool {
        self.rec.is_some()
    }

    /// Sends the training layout: losses, frames, coordinates, V(q), energy.
    pub fn training_blueprint(&self) -> Result<()> {
        let Some(rec) = &self.rec else { return Ok(()) };
        use rerun::blueprint::{
            Blueprint, BlueprintActivation, Grid, Spatial2DView, TimeSeriesView,
        };
        let grid = Grid::new([
            TimeSeriesView::new("losses").with_origin("/train").into(),
            Spatial2DView::new("true (top) vs predicted (bottom)")
                .with_origin("/frames")
                .into(),
            Spatial2DView::new("learned vs true coordinates")
                .with_origin("/coordinates")
                .into(),
            Spatial2DView::new("learned V(q1) vs true (standardised)")
                .with_origin("/potential")
                .into(),
            Spatial2DView::new("learned energy along the rollout")
                .with_origin("/energy")
                .into(),
        ]);
        Blueprint::new(grid)
            .send(rec, BlueprintActivation::default())
            .map_err(rr_err)
    }

    /// Logs one step's loss terms on the `step` timeline.
    pub fn step(&self, s: &crate::run::StepLog) {
        let Some(rec) = &self.rec else { return };
        rec.set_time_sequence("step", s.step as i64);
        for (name, v) in [
            ("loss", s.loss),
            ("recon", s.recon),
            ("kl", s.kl),
            ("norm_penalty", s.norm_penalty),
            ("lr", s.lr),
        ] {
            let _ = rec.log(format!("train/{name}"), &rerun::Scalars::single(v));
        }
    }

    /// Flushes the file (and the viewer, if any) with a timeout.
    pub fn finish(self) -> Result<()> {
        if let Some(rec) = self.rec {
            rec.flush_with_timeout(Duration::from_secs(10))
                .map_err(rr_err)?;
        }
        Ok(())
    }

    /// The recording, for callers that log their own entities.
    pub fn stream(&self) -> Option<&rerun::RecordingStream> {
        self.rec.as_ref()
    }
}

/// Starts `rerun` (the pip viewer) if it is on PATH and waits up to 5 s for
/// its port; returns the address to try.
fn spawn_viewer() -> String {
    if !probe(DEFAULT_ADDR, Duration::from_millis(200)) {
        let started = std::process::Command::new("rerun")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .is_ok();
        if started {
            for _ in 0..25 {
                if probe(DEFAULT_ADDR, Duration::from_millis(100)) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(200));
            }
        }
    }
    DEFAULT_ADDR.to_string()
}

/// A fixed trajectory to watch during training: `frames` frames from a
/// sampled initial state under zero control, simulated and rendered.
#[derive(Debug, Clone)]
pub struct Probe {
    /// Which system.
    pub system: SystemKind,
    /// True states, one per frame.
    pub states: Vec<Vec<f64>>,
    /// Frames, C x H x W bytes each.
    pub frames: Vec<Vec<u8>>,
}

impl Probe {
    /// Simulates and renders the probe trajectory of `system` (seed `seed`).
    pub fn new(system: SystemKind, frames: usize, seed: u64) -> Result<Self> {
        let spec = system.spec();
        let s0 = crate::data::generate::candidate_state(spec, seed, 0);
        let u = vec![0.0; spec.control_dim()];
        let mut sim = Simulator::new(spec)?;
        let states = sim.rollout(&s0, &u, frames)?;
        let mut r = FrameRenderer::new(&sim)?;
        let frames = states
            .iter()
            .map(|s| r.render_state(&mut sim, s))
            .collect::<Result<_>>()?;
        Ok(Self {
            system,
            states,
            frames,
        })
    }
}

/// A row of frames (C x H x W bytes each) as one H x (n W) image, grey or RGB.
fn strip(spec: &SystemSpec, frames: &[Vec<u8>]) -> rerun::Image {
    let img = spec.image;
    let (h, w) = (img.height, img.width);
    // Grey stays one byte a pixel; anything else becomes RGB.
    let c = if img.channels == 1 { 1 } else { 3 };
    let n = frames.len();
    let mut out = vec![0u8; h * w * n * c];
    for (k, f) in frames.iter().enumerate() {
        for y in 0..h {
            for x in 0..w {
                let px = crate::viz::frames::pixel_rgb(f, img, y * w + x);
                let at = ((y * n * w) + k * w + x) * c;
                out[at..at + c].copy_from_slice(&px[..c]);
            }
        }
    }
    let size = [(n * w) as u32, h as u32];
    if c == 1 {
        rerun::Image::from_l8(out, size)
    } else {
        rerun::Image::from_rgb24(out, size)
    }
}

/// Two named curves (x, y) as line strips, the second drawn in grey.
fn curves(a: &[(f32, f32)], b: &[(f32, f32)]) -> rerun::LineStrips2D {
    rerun::LineStrips2D::new([a.to_vec(), b.to_vec()])
        .with_colors([
            rerun::Color::from_rgb(255, 160, 0),
            rerun::Color::from_rgb(160, 160, 160),
        ])
        .with_labels(["learned", "true"])
}

fn standardised(v: &[f64]) -> Vec<f64> {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(1e-12);
    v.iter().map(|x| (x - m) / s).collect()
}

/// Logs what the model makes of the probe after `epoch`: true vs predicted
/// frames (RK4 from the first two), learned vs true coordinates of every
/// frame (standardised, as the learned ones have their own offset and
/// scale), the learned V(q1) against the true one over a grid, and the
/// learned energy along the predicted rollout. Images are y-down; curves
/// are drawn with y negated so they read the usual way.
pub fn log_epoch(
    log: &RunLog,
    epoch: u64,
    model: &CaVae,
    probe: &Probe,
    device: &Device,
) -> Result<()> {
    let Some(rec) = log.stream() else {
        return Ok(());
    };
    let spec = probe.system.spec();
    rec.set_time_sequence("epoch", epoch as i64);
    let px = spec.image.len();
    let frame = |f: &[u8]| {
        let v: Vec<f32> = f.iter().map(|&x| x as f32 / 255.0).collect();
        Tensor::<2>::from_data(TensorData::new(v, [1, px]), device)
    };
    let steps = probe.frames.len() - 1;
    let u = Tensor::<2>::zeros([1, spec.control_dim()], device);
    let (z0, _) = model.initial_state::<rand_chacha::ChaCha8Rng>(
        frame(&probe.frames[0]),
        frame(&probe.frames[1]),
        &u,
        None,
    );
    let zs = model.rollout(z0, u, steps, Integrator::Rk4);
    let pred: Vec<f32> = model
        .decode(Tensor::cat(zs.clone(), 0))
        .try_into_vec_as::<f32>()
        .map_err(|e| Error::invalid("rerun", format!("{e:?}")))?;
    let pred: Vec<Vec<u8>> = pred
        .chunks(px)
        .map(|f| {
            f.iter()
                .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
                .collect()
        })
        .collect();
    let every = |v: &[Vec<u8>]| v.iter().step_by(4).cloned().collect::<Vec<_>>();
    let _ = rec.log("frames/true", &strip(spec, &every(&probe.frames)));
    let _ = rec.log(
        "frames/predicted",
        &strip(spec, &every(&pred)).with_draw_order(1.0),
    );
    // The rest compares with the system's coordinates, which a Cartesian
    // latent (PAIG) or an abstract one (HGN) does not have.
    if model.cartesian() || model.abstract_latent() {
        return Ok(());
    }
    // Coordinates of every true frame through the encoder.
    let all: Vec<f32> = probe
        .frames
        .iter()
        .flat_map(|f| f.iter().map(|&x| x as f32 / 255.0))
        .collect();
    let x = Tensor::<2>::from_data(TensorData::new(all, [probe.frames.len(), px]), device);
    let q: Vec<f32> = model
        .coordinates(x)
        .try_into_vec_as::<f32>()
        .map_err(|e| Error::invalid("rerun", format!("{e:?}")))?;
    let n = spec.nq();
    for (j, c) in spec.coordinates.iter().enumerate() {
        let learned: Vec<f64> = q.chunks(n).map(|r| r[j] as f64).collect();
        let truth: Vec<f64> = probe.states.iter().map(|s| s[j]).collect();
        let pts = |v: &[f64]| {
            standardised(v)
                .iter()
                .enumerate()
                .map(|(t, y)| (t as f32, -(*y as f32) * 4.0))
                .collect::<Vec<_>>()
        };
        let _ = rec.log(
            format!("coordinates/{}", c.name),
            &curves(&pts(&learned), &pts(&truth)),
        );
    }
    if let Some(parts) = model.parts() {
        let truth = crate::sim::truth::TrueModel::new(probe.system)
            .map_err(|e| Error::invalid("rerun", e.to_string()))?;
        // V over q1 in [-pi, pi], the other coordinates at 0.
        let g = 128;
        let qs: Vec<f32> = (0..g)
            .flat_map(|i| {
                let mut row = vec![0.0f32; n];
                row[0] = (-std::f64::consts::PI
                    + 2.0 * std::f64::consts::PI * i as f64 / (g - 1) as f64)
                    as f32;
                row
            })
            .collect();
        let qt = Tensor::<2>::from_data(TensorData::new(qs.clone(), [g, n]), device);
        let v: Vec<f64> = parts
            .potential(model.embedding().embed(qt))
            .try_into_vec_as::<f32>()
            .map_err(|e| Error::invalid("rerun", format!("{e:?}")))?
            .into_iter()
            .map(|x| x as f64)
            .collect();
        let tv: Vec<f64> = qs
            .chunks(n)
            .map(|r| truth.potential(&r.iter().map(|&x| x as f64).collect::<Vec<_>>()))
            .collect();
        let pts = |v: &[f64]| {
            standardised(v)
                .iter()
                .zip(qs.chunks(n))
                .map(|(y, r)| (r[0] * 20.0, -(*y as f32) * 10.0))
                .collect::<Vec<_>>()
        };
        let _ = rec.log("potential/V", &curves(&pts(&v), &pts(&tv)));
        // Learned energy 1/2 qdot^T M qdot + V along the predicted rollout.
        let energy: Vec<f32> = model
            .energy(Tensor::cat(zs, 0))
            .expect("a model with parts has an energy")
            .try_into_vec_as::<f32>()
            .map_err(|err| Error::invalid("rerun", format!("{err:?}")))?;
        let pts: Vec<(f32, f32)> = energy
            .iter()
            .enumerate()
            .map(|(t, &y)| (t as f32 * 4.0, -(y - energy[0]) * 10.0))
            .collect();
        let _ = rec.log("energy/learned", &rerun::LineStrips2D::new([pts]));
    }
    Ok(())
}

/// The .rrd path of a run folder.
pub fn rrd_path(run_root: &Path) -> PathBuf {
    run_root.join("run.rrd")
}

/// Logs a prediction frame by frame (timeline `frame`): the true and the
/// predicted frame and the per-pixel MSE, with a blueprint of the three.
pub fn log_prediction(
    log: &RunLog,
    spec: &SystemSpec,
    p: &crate::predict::Prediction,
) -> Result<()> {
    let Some(rec) = log.stream() else {
        return Ok(());
    };
    use rerun::blueprint::{Blueprint, BlueprintActivation, Grid, Spatial2DView, TimeSeriesView};
    Blueprint::new(Grid::new([
        Spatial2DView::new("true")
            .with_origin("/predict/true")
            .into(),
        Spatial2DView::new("predicted")
            .with_origin("/predict/predicted")
            .into(),
        TimeSeriesView::new("per-pixel MSE")
            .with_origin("/predict/mse")
            .into(),
    ]))
    .send(rec, BlueprintActivation::default())
    .map_err(rr_err)?;
    for (t, ((a, b), m)) in p
        .truth
        .iter()
        .zip(&p.predicted)
        .zip(&p.mse_per_step)
        .enumerate()
    {
        rec.set_time_sequence("frame", t as i64);
        let _ = rec.log("predict/true", &strip(spec, std::slice::from_ref(a)));
        let _ = rec.log("predict/predicted", &strip(spec, std::slice::from_ref(b)));
        let _ = rec.log("predict/mse", &rerun::Scalars::single(*m));
    }
    Ok(())
}

/// Logs a controlled episode on the timeline `step`: the rendered frames
/// the controller saw, its coordinates against the true ones (and the goal),
/// and the controls, under a blueprint showing all three.
pub fn log_control(log: &RunLog, spec: &SystemSpec, ep: &crate::control::Episode) -> Result<()> {
    let Some(rec) = log.stream() else {
        return Ok(());
    };
    use rerun::blueprint::{Blueprint, BlueprintActivation, Grid, Spatial2DView, TimeSeriesView};
    Blueprint::new(Grid::new([
        Spatial2DView::new("frames")
            .with_origin("/control/frame")
            .into(),
        TimeSeriesView::new("coordinates")
            .with_origin("/control/coordinates")
            .into(),
        TimeSeriesView::new("controls")
            .with_origin("/control/u")
            .into(),
    ]))
    .send(rec, BlueprintActivation::default())
    .map_err(rr_err)?;
    for (t, state) in ep.states.iter().enumerate() {
        rec.set_time_sequence("step", t as i64);
        if let Some(f) = ep.frames.get(t) {
            let _ = rec.log("control/frame", &strip(spec, std::slice::from_ref(f)));
        }
        for (j, c) in spec.coordinates.iter().enumerate() {
            let _ = rec.log(
                format!("control/coordinates/{}/true", c.name),
                &rerun::Scalars::single(state[j]),
            );
            if let Some(q) = ep.observed.get(t) {
                let _ = rec.log(
                    format!("control/coordinates/{}/observed", c.name),
                    &rerun::Scalars::single(q[j]),
                );
                let _ = rec.log(
                    format!("control/coordinates/{}/goal (observed)", c.name),
                    &rerun::Scalars::single(ep.goal_observed[j]),
                );
            }
        }
        if let Some(u) = ep.controls.get(t) {
            for (i, name) in spec.control_names.iter().enumerate() {
                let _ = rec.log(format!("control/u/{name}"), &rerun::Scalars::single(u[i]));
            }
        }
    }
    Ok(())
}

/// A training run's rerun logging: the recording in `RUN/run.rrd` with the
/// training blueprint, and the probe trajectory shown after every epoch.
pub struct TrainingLog {
    log: RunLog,
    probe: Option<Probe>,
    device: Device,
}

impl TrainingLog {
    /// Opens the recording of the run in `run_root` for `mode` (the probe is
    /// simulated only when something is recorded). A skipped viewer is said
    /// on stderr.
    pub fn open(
        mode: &RerunMode,
        cfg: &crate::run::config::Config,
        run_root: &Path,
    ) -> Result<Self> {
        let log = RunLog::open(mode, &rrd_path(run_root))?;
        if let Some(n) = &log.note {
            eprintln!("{n}");
        }
        let probe = if log.enabled() {
            log.training_blueprint()?;
            Some(Probe::new(cfg.system, 40, cfg.train.seed)?)
        } else {
            None
        };
        Ok(Self {
            log,
            probe,
            // The model's device: the probe's frames go to it.
            device: cfg.train.device.training()?,
        })
    }

    /// Logs one step's loss terms.
    pub fn step(&self, s: &crate::run::StepLog) {
        self.log.step(s);
    }

    /// Logs the probe after `epoch`; a failure is a warning, never a stopped run.
    pub fn epoch(&self, epoch: u64, model: &CaVae) {
        if let Some(p) = &self.probe {
            if let Err(e) = log_epoch(&self.log, epoch, model, p, &self.device) {
                eprintln!("warning: rerun logging of epoch {epoch} failed: {e}");
            }
        }
    }

    /// Flushes the recording.
    pub fn finish(self) -> Result<()> {
        self.log.finish()
    }
}
