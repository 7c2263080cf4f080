//! Where the controller's observations come from: true states, or rendered
//! frames through a trained model's encoder.
use super::filter::VelocityFilter;
use super::law::{coordinates, embed, Observation};
use crate::error::Result;
use crate::model::encoder::{velocity, Code};
use crate::model::{CaVae, StartVelocity};
use crate::run::config::FilterPrediction;
use crate::sim::{FrameRenderer, Simulator};
use crate::system::{CoordKind, DT};
use burn::tensor::{Device, Tensor, TensorData};

/// Where the controller's observations come from.
pub trait Observer {
    /// The goal configuration q* in the observer's coordinates, from the
    /// true goal configuration.
    fn goal(&mut self, sim: &mut Simulator, goal: &[f64]) -> Result<Vec<f64>>;
    /// Observes `state`, the successor of the state observed last (None at
    /// the start). Returns the observation and the frame it came from, if any.
    fn observe(
        &mut self,
        sim: &mut Simulator,
        state: &[f64],
    ) -> Result<(Observation, Option<Vec<u8>>)>;
    /// The control held from the last observed state to the next.
    fn applied(&mut self, _u: &[f64]) {}
}

/// True states, as the true model's coordinates: the test of the loop.
pub struct TrueStates;

impl Observer for TrueStates {
    fn goal(&mut self, _sim: &mut Simulator, goal: &[f64]) -> Result<Vec<f64>> {
        Ok(goal.to_vec())
    }

    fn observe(
        &mut self,
        sim: &mut Simulator,
        state: &[f64],
    ) -> Result<(Observation, Option<Vec<u8>>)> {
        let spec = sim.spec();
        let n = spec.nq();
        Ok((
            Observation {
                embedding: embed(&spec.kinds(), &state[..n]),
                velocity: state[n..].to_vec(),
            },
            None,
        ))
    }
}

/// Rendered frames through a trained model's encoder; velocities by the
/// model's own finite difference of successive encodings, or by an
/// alpha-beta filter of them.
pub struct ImageObserver<'a> {
    model: &'a CaVae,
    renderer: FrameRenderer,
    device: Device,
    previous: Option<Vec<Code>>,
    filter: Option<VelocityFilter>,
    /// The filter's track (coordinates, velocities) after the last frame.
    track: Option<(Vec<f64>, Vec<f64>)>,
    /// Frames observed this episode.
    frames: usize,
    /// The control applied since the last frame.
    last_u: Vec<f64>,
}

impl<'a> ImageObserver<'a> {
    /// An observer rendering with a new off-screen renderer for `sim`.
    pub fn new(
        model: &'a CaVae,
        sim: &Simulator,
        device: &Device,
        filter: Option<VelocityFilter>,
    ) -> Result<Self> {
        Ok(Self {
            model,
            renderer: FrameRenderer::new(sim)?,
            device: device.clone(),
            previous: None,
            filter,
            track: None,
            frames: 0,
            last_u: Vec::new(),
        })
    }

    /// Sets the velocity filter of the episodes to come.
    pub fn set_filter(&mut self, filter: Option<VelocityFilter>) {
        self.filter = filter;
    }

    /// Forgets the previous frame (a new episode).
    pub fn reset(&mut self) {
        self.previous = None;
        self.track = None;
        self.frames = 0;
        self.last_u.clear();
    }

    /// One row [1, n] on the model's device.
    fn row(&self, x: &[f64]) -> Tensor<2> {
        let x: Vec<f32> = x.iter().map(|&x| x as f32).collect();
        let n = x.len();
        Tensor::<2>::from_data(TensorData::new(x, [1, n]), &self.device)
    }

    /// The track (q, qdot) one frame on under the learned dynamics and the
    /// control applied since (RK4, as the evaluation).
    fn predict_learned(&self, q: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let kinds = self.model.embedding().kinds();
        let mut z = embed(kinds, q);
        let de = z.len();
        z.extend(v);
        let z1 = to_f64(
            self.model
                .rollout(
                    self.row(&z),
                    self.row(&self.last_u),
                    1,
                    crate::model::integrate::Integrator::Rk4,
                )
                .pop()
                .expect("a rollout of one step has two states"),
        );
        let (e1, v1) = z1.split_at(de);
        (coordinates(kinds, e1), v1.to_vec())
    }

    /// The filter's velocity for this frame's codes, given the plain
    /// difference `diff`: the first two frames start the track (at the
    /// encoding, with the plain difference as velocity), later ones update
    /// it. Only the velocity is used: the track's position lags the
    /// encoding wherever the prediction is biased (measured on the cartpole:
    /// the pole held 0.3 rad off the goal), while the encoding's own error
    /// is a fraction of a pixel.
    fn filtered(&mut self, f: VelocityFilter, codes: &[Code], diff: Vec<f64>) -> Vec<f64> {
        let angle: Vec<bool> = (self.model.embedding().kinds().iter())
            .map(|&k| k == CoordKind::Angle)
            .collect();
        let measured: Vec<f64> = codes
            .iter()
            .flat_map(|c| to_f64(c.mean_coordinate()))
            .collect();
        let Some((q, v)) = self.track.take().filter(|_| self.frames >= 2) else {
            self.track = Some((measured, diff.clone()));
            return diff;
        };
        let (q1, v1) = match f.0.predict {
            FilterPrediction::Learned if !self.last_u.is_empty() => {
                let predicted = self.predict_learned(&q, &v);
                f.correct((&predicted.0, &predicted.1), &measured, &angle, DT)
            }
            _ => f.step((&q, &v), &measured, &angle, DT),
        };
        self.track = Some((q1, v1.clone()));
        v1
    }

    /// A velocity `v` of this frame's embedding moved `by` seconds under
    /// the control last applied.
    fn shifted(&self, embedding: &[f64], v: Vec<f64>, by: f64) -> Vec<f64> {
        let mut z = embedding.to_vec();
        let de = z.len();
        z.extend(&v);
        let m = self.model.spec().control_dim();
        let u = match self.last_u.len() {
            0 => vec![0.0; m],
            _ => self.last_u.clone(),
        };
        let z = to_f64(self.model.shift_velocity(self.row(&z), &self.row(&u), by));
        z[de..].to_vec()
    }

    fn encode(&mut self, sim: &mut Simulator, state: &[f64]) -> Result<(Vec<Code>, Vec<u8>)> {
        let frame = self.renderer.render_state(sim, state)?;
        let v: Vec<f32> = frame.iter().map(|&x| x as f32 / 255.0).collect();
        let x = Tensor::<2>::from_data(TensorData::new(v, [1, frame.len()]), &self.device);
        Ok((self.model.encode(x), frame))
    }
}

fn to_f64(t: Tensor<2>) -> Vec<f64> {
    t.try_into_vec_as::<f32>()
        .expect("float tensor")
        .into_iter()
        .map(f64::from)
        .collect()
}

impl Observer for ImageObserver<'_> {
    fn goal(&mut self, sim: &mut Simulator, goal: &[f64]) -> Result<Vec<f64>> {
        // One image of the goal, at rest.
        let mut state = goal.to_vec();
        state.extend(vec![0.0; goal.len()]);
        let (codes, _) = self.encode(sim, &state)?;
        Ok(codes
            .iter()
            .flat_map(|c| to_f64(c.mean_coordinate()))
            .collect())
    }

    fn observe(
        &mut self,
        sim: &mut Simulator,
        state: &[f64],
    ) -> Result<(Observation, Option<Vec<u8>>)> {
        let (codes, frame) = self.encode(sim, state)?;
        let embedding: Vec<f64> = codes
            .iter()
            .flat_map(|c| to_f64(c.mean_embedding()))
            .collect();
        let mut velocity: Vec<f64> = match &self.previous {
            Some(prev) => prev
                .iter()
                .zip(&codes)
                .flat_map(|(a, b)| to_f64(velocity(a, b, DT)))
                .collect(),
            None => vec![0.0; codes.len()],
        };
        // The difference is the last step's mean velocity; a model that
        // reads velocities at their instant (start_velocity: corrected)
        // gets it moved to this frame.
        if self.previous.is_some() && self.model.start_velocity() == StartVelocity::Corrected {
            velocity = self.shifted(&embedding, velocity, DT / 2.0);
        }
        if let Some(f) = self.filter {
            velocity = self.filtered(f, &codes, velocity);
        }
        self.frames += 1;
        self.previous = Some(codes);
        Ok((
            Observation {
                embedding,
                velocity,
            },
            Some(frame),
        ))
    }

    fn applied(&mut self, u: &[f64]) {
        self.last_u = u.to_vec();
    }
}
