//! The energy-based control law and the models it runs on: the closed-form
//! one on true coordinates and a trained model's learned V and g.
use crate::error::{Error, Result};
use crate::model::lagrangian::LagrangianParts;
use crate::model::CaVae;
use crate::physics::ClosedForm;
use crate::sim::truth::TrueModel;
use crate::system::CoordKind;
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::{DMatrix, DVector};

pub use crate::run::config::MassAt;

/// The controller's gains: diagonal, or diagonal rates shaped by a
/// mass matrix (`--gains auto`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gains {
    /// Proportional gains, one per coordinate.
    pub kp: Vec<f64>,
    /// Derivative gains, one per coordinate.
    pub kd: Vec<f64>,
    /// M(q*) row by row, multiplying the gain terms: with kp = w^2 and
    /// kd = 2 z w, every coordinate then settles like a damped oscillator
    /// of frequency w and damping ratio z near the goal, whatever common
    /// scale M, V and g were learned at. None: the plain diagonal gains.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<Vec<f64>>,
    /// Where the mass matrix that shapes the gains is taken (with `mass`).
    #[serde(default, skip_serializing_if = "MassAt::is_goal")]
    pub mass_at: MassAt,
}

impl Gains {
    /// Diagonal gains.
    pub fn diagonal(kp: Vec<f64>, kd: Vec<f64>) -> Self {
        Self {
            kp,
            kd,
            mass: None,
            mass_at: MassAt::Goal,
        }
    }

    /// Gains derived from the model at the goal (`--gains auto`): rates
    /// w^2 and 2 z w shaped by M(q*), so that near q* the closed loop is
    /// M(q*) (qddot + 2 z w qdot + w^2 e) = 0 for every coordinate.
    pub fn auto(model: &dyn ControlModel, goal: &[f64], omega: f64, zeta: f64) -> Self {
        let kinds = model.kinds();
        let n = kinds.len();
        let m = model.mass_matrix(&embed(&kinds, goal));
        Self {
            kp: vec![omega * omega; n],
            kd: vec![2.0 * zeta * omega; n],
            mass: Some(m.transpose().iter().copied().collect()),
            mass_at: MassAt::Goal,
        }
    }

    /// These gains with the mass matrix taken at `at` (auto gains only).
    pub fn with_mass_at(self, at: MassAt) -> Self {
        Self {
            mass_at: at,
            ..self
        }
    }
}

/// The closed-loop natural frequency (rad/s) of `--gains auto` unless given.
pub const AUTO_OMEGA: f64 = 5.0;
/// The closed-loop damping ratio of `--gains auto` unless given.
pub const AUTO_ZETA: f64 = 0.7;

/// What the controller knows at one step, in the model's coordinates:
/// the embedding (cos, sin per angle, the value per position) and qdot.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// e(q).
    pub embedding: Vec<f64>,
    /// qdot.
    pub velocity: Vec<f64>,
}

/// The model the controller cancels the potential of: dV/dq and g(q) at an
/// embedded configuration.
pub trait ControlModel {
    /// Coordinate kinds, in order.
    fn kinds(&self) -> Vec<CoordKind>;
    /// dV/dq [n].
    fn potential_grad(&self, e: &[f64]) -> DVector<f64>;
    /// g(q) [n, m].
    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64>;
    /// M(q) [n, n].
    fn mass_matrix(&self, e: &[f64]) -> DMatrix<f64>;
}

/// Coordinates from an embedding (atan2 for angles).
pub fn coordinates(kinds: &[CoordKind], e: &[f64]) -> Vec<f64> {
    let mut at = 0;
    kinds
        .iter()
        .map(|k| match k {
            CoordKind::Angle => {
                at += 2;
                e[at - 1].atan2(e[at - 2])
            }
            CoordKind::Position => {
                at += 1;
                e[at - 1]
            }
        })
        .collect()
}

/// The embedding of coordinates q.
pub fn embed(kinds: &[CoordKind], q: &[f64]) -> Vec<f64> {
    kinds
        .iter()
        .zip(q)
        .flat_map(|(k, &x)| match k {
            CoordKind::Angle => vec![x.cos(), x.sin()],
            CoordKind::Position => vec![x],
        })
        .collect()
}

/// The true model (read off MuJoCo) on true coordinates: what the
/// true-state controller runs with, for any system.
impl ControlModel for TrueModel {
    fn kinds(&self) -> Vec<CoordKind> {
        self.kind().spec().kinds()
    }

    fn potential_grad(&self, e: &[f64]) -> DVector<f64> {
        TrueModel::potential_grad(self, &coordinates(&self.kinds(), e))
    }

    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        TrueModel::input_matrix(self, &coordinates(&self.kinds(), e))
    }

    fn mass_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        TrueModel::mass(self, &coordinates(&self.kinds(), e))
    }
}

/// The paper systems' closed-form model on true coordinates: the oracle the
/// tests hold [`TrueModel`]'s control against.
impl ControlModel for ClosedForm {
    fn kinds(&self) -> Vec<CoordKind> {
        self.kind().spec().kinds()
    }

    fn potential_grad(&self, e: &[f64]) -> DVector<f64> {
        ClosedForm::potential_grad(self, &coordinates(&self.kinds(), e))
    }

    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        ClosedForm::input_matrix(self, &coordinates(&self.kinds(), e))
    }

    fn mass_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        ClosedForm::mass(self, &coordinates(&self.kinds(), e))
    }
}

/// A trained model's learned V and g (None for a model without them: MLP
/// dynamics).
pub struct LearnedControl<'a> {
    model: &'a CaVae,
    device: Device,
}

impl<'a> LearnedControl<'a> {
    /// The learned parts of `model`, or why it cannot be controlled.
    pub fn new(model: &'a CaVae, device: &Device) -> Result<Self> {
        if model.parts().is_none() {
            return Err(Error::invalid(
                "run",
                "the energy-based controller needs a learned V(q) and g(q); this run has MLP or Hamiltonian (HGN) dynamics",
            ));
        }
        if model.cartesian() {
            return Err(Error::invalid(
                "run",
                "the energy-based controller works on the system's coordinates; this run's latent is Cartesian (PAIG)",
            ));
        }
        Ok(Self {
            model,
            device: device.clone(),
        })
    }

    fn tensor(&self, e: &[f64]) -> Tensor<2> {
        let v: Vec<f32> = e.iter().map(|&x| x as f32).collect();
        Tensor::<2>::from_data(TensorData::new(v, [1, e.len()]), &self.device)
    }
}

impl ControlModel for LearnedControl<'_> {
    fn kinds(&self) -> Vec<CoordKind> {
        self.model.embedding().kinds().to_vec()
    }

    fn potential_grad(&self, e: &[f64]) -> DVector<f64> {
        let parts = self.model.parts().expect("checked in new");
        let et = self.tensor(e);
        let t = self.model.embedding().tangents(et.clone());
        let (_, dv) = parts.potential_jvp(et, t);
        let v: Vec<f32> = dv.try_into_vec_as::<f32>().expect("float tensor");
        DVector::from_iterator(v.len(), v.into_iter().map(f64::from))
    }

    fn input_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        let parts = self.model.parts().expect("checked in new");
        let g = parts.input_matrix(self.tensor(e));
        let [_, n, m] = g.dims();
        let v: Vec<f32> = g.try_into_vec_as::<f32>().expect("float tensor");
        DMatrix::from_row_iterator(n, m, v.into_iter().map(f64::from))
    }

    fn mass_matrix(&self, e: &[f64]) -> DMatrix<f64> {
        let parts = self.model.parts().expect("checked in new");
        let et = self.tensor(e);
        let t = self.model.embedding().tangents(et.clone());
        let (m, _) = parts.mass_jvp(et, t);
        let [_, n, _] = m.dims();
        let v: Vec<f32> = m.try_into_vec_as::<f32>().expect("float tensor");
        DMatrix::from_row_iterator(n, n, v.into_iter().map(f64::from))
    }
}

/// The control law, unclipped: g^T (g g^T)^-1 (dV/dq - Kp e - Kd qdot)
/// (with `gains.mass`, dV/dq - M (kp e + kd qdot), M at the goal or at the
/// observed state as `gains.mass_at` says),
/// computed as the pseudo-inverse of g (the same for the fully actuated
/// systems here, where g has full row rank, and still defined where a
/// learned g is near singular).
pub fn control_law(
    model: &dyn ControlModel,
    obs: &Observation,
    goal: &[f64],
    gains: &Gains,
) -> Vec<f64> {
    let kinds = model.kinds();
    let q = coordinates(&kinds, &obs.embedding);
    let n = kinds.len();
    let err: Vec<f64> = kinds
        .iter()
        .enumerate()
        .map(|(j, k)| match k {
            CoordKind::Angle => (q[j] - goal[j]).sin(),
            CoordKind::Position => q[j] - goal[j],
        })
        .collect();
    let dv = model.potential_grad(&obs.embedding);
    let pd = DVector::from_iterator(
        n,
        (0..n).map(|j| gains.kp[j] * err[j] + gains.kd[j] * obs.velocity[j]),
    );
    let pd = match (&gains.mass, gains.mass_at) {
        (Some(_), MassAt::State) => model.mass_matrix(&obs.embedding) * pd,
        (Some(m), MassAt::Goal) => DMatrix::from_row_slice(n, n, m) * pd,
        (None, _) => pd,
    };
    let tau = dv - pd;
    let g = model.input_matrix(&obs.embedding);
    let pinv = g
        .clone()
        .pseudo_inverse(1e-9)
        .unwrap_or_else(|_| DMatrix::zeros(g.ncols(), g.nrows()));
    (pinv * tau).iter().copied().collect()
}
