//! The true M(q), V(q) and g(q) of a system read off MuJoCo itself, for any
//! MJCF model: the mass matrix from `mj_fullM`, the potential from
//! `mj_energyPos`, its gradient as the bias force at rest, and g(q) as the
//! joint force per unit of each control. For the three paper systems the
//! closed-form equations (`src/physics.rs`) are the oracle these must match
//! (`tests/physics.rs`). [`TrueModel`] wraps these for everything that
//! compares against the truth: eval's V and M^-1 g, the figures, the
//! true-state controller, the true Lagrangian parts.
use super::Simulator;
use crate::error::{Error, Result};
use crate::system::SystemKind;
use nalgebra::{DMatrix, DVector};
use std::cell::RefCell;

/// Step of the central differences that give dM/dq (MuJoCo has no
/// derivative of M): the error is O(h^2) times M's third derivative, far
/// below 1e-6 for smooth models.
const MASS_GRAD_STEP: f64 = 1e-5;

impl Simulator {
    /// Puts the model at configuration `q`, at rest, under `u`, and runs the
    /// position and velocity stages (what every quantity below reads).
    fn at_rest(&mut self, q: &[f64], u: &[f64]) -> Result<()> {
        let n = self.spec().nq();
        if q.len() != n {
            return Err(Error::invalid(
                "q",
                format!("{} has {n} coordinates, got {}", self.spec().name, q.len()),
            ));
        }
        let mut state = q.to_vec();
        state.extend(std::iter::repeat_n(0.0, n));
        self.set(&state, u)
    }

    /// M(q) [n, n] (leaves the simulator at q, at rest).
    pub fn mass_matrix(&mut self, q: &[f64]) -> Result<DMatrix<f64>> {
        let zero = vec![0.0; self.spec().control_dim()];
        self.at_rest(q, &zero)?;
        let n = q.len();
        let mut m = vec![0.0; n * n];
        self.data_mut()
            .full_m(&mut m)
            .map_err(|e| Error::Mujoco(format!("mj_fullM: {e}")))?;
        Ok(DMatrix::from_row_slice(n, n, &m))
    }

    /// V(q), MuJoCo's potential energy (gravity and springs), zero where
    /// MuJoCo puts it (leaves the simulator at q, at rest).
    pub fn potential(&mut self, q: &[f64]) -> Result<f64> {
        let zero = vec![0.0; self.spec().control_dim()];
        self.at_rest(q, &zero)?;
        let data = self.data_mut();
        data.energy_pos();
        Ok(data.energy()[0])
    }

    /// dV/dq: the bias force at rest, where the Coriolis terms vanish
    /// and only gravity remains (leaves the simulator at q, at rest).
    pub fn potential_grad(&mut self, q: &[f64]) -> Result<DVector<f64>> {
        let zero = vec![0.0; self.spec().control_dim()];
        self.at_rest(q, &zero)?;
        Ok(DVector::from_column_slice(self.data_mut().qfrc_bias()))
    }

    /// g(q) [n, m]: column j is the joint force of a unit control j
    /// (leaves the simulator at q, at rest, under zero control).
    pub fn input_matrix(&mut self, q: &[f64]) -> Result<DMatrix<f64>> {
        let m = self.spec().control_dim();
        let mut zero = vec![0.0; m];
        self.at_rest(q, &zero)?;
        let base = DVector::from_column_slice(self.data_mut().qfrc_actuator());
        let mut g = DMatrix::zeros(q.len(), m);
        for j in 0..m {
            zero[j] = 1.0;
            self.at_rest(q, &zero)?;
            let f = DVector::from_column_slice(self.data_mut().qfrc_actuator());
            g.set_column(j, &(f - &base));
            zero[j] = 0.0;
        }
        self.at_rest(q, &zero)?;
        Ok(g)
    }
}

/// The true Lagrangian model of any system, M(q), V(q) and g(q), read off
/// its MJCF model by MuJoCo; qddot is MuJoCo's own (damping and springs
/// included). Holds a simulator of its own, so reading it disturbs no
/// episode.
pub struct TrueModel {
    sim: RefCell<Simulator>,
}

impl TrueModel {
    /// The true model of `kind` (fails only where its MJCF does not load).
    pub fn new(kind: SystemKind) -> Result<Self> {
        Ok(Self {
            sim: RefCell::new(Simulator::new(kind.spec())?),
        })
    }

    /// Which system.
    pub fn kind(&self) -> SystemKind {
        self.sim.borrow().spec().kind
    }

    /// `read` at q (or a state); a wrong length is a caller's bug, as an
    /// index out of range would be.
    fn at<T>(&self, q: &[f64], read: impl FnOnce(&mut Simulator, &[f64]) -> Result<T>) -> T {
        let mut sim = self.sim.borrow_mut();
        // The name from the borrowed simulator: self.kind() would borrow
        // it a second time.
        let name = sim.spec().name;
        read(&mut sim, q).unwrap_or_else(|e| panic!("true model of {name}: {e}"))
    }

    /// Mass matrix M(q).
    pub fn mass(&self, q: &[f64]) -> DMatrix<f64> {
        self.at(q, Simulator::mass_matrix)
    }

    /// dM/dq_k for every k, by central differences of M.
    pub fn mass_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        (0..q.len())
            .map(|k| {
                let mut shifted = q.to_vec();
                shifted[k] = q[k] + MASS_GRAD_STEP;
                let plus = self.mass(&shifted);
                shifted[k] = q[k] - MASS_GRAD_STEP;
                (plus - self.mass(&shifted)) / (2.0 * MASS_GRAD_STEP)
            })
            .collect()
    }

    /// Potential energy V(q), zero where MuJoCo puts it.
    pub fn potential(&self, q: &[f64]) -> f64 {
        self.at(q, Simulator::potential)
    }

    /// dV/dq.
    pub fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        self.at(q, Simulator::potential_grad)
    }

    /// Input matrix g(q): generalised force = g(q) u.
    pub fn input_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        self.at(q, Simulator::input_matrix)
    }

    /// qddot at `state` under `u`, as MuJoCo integrates it.
    pub fn acceleration(&self, state: &[f64], u: &[f64]) -> Vec<f64> {
        self.at(state, |sim, s| {
            sim.set(s, u)?;
            Ok(sim.acceleration())
        })
    }

    /// Total energy T + V.
    pub fn energy(&self, state: &[f64]) -> f64 {
        let n = state.len() / 2;
        let (q, qd) = state.split_at(n);
        let qd = DVector::from_row_slice(qd);
        0.5 * (qd.transpose() * self.mass(q) * &qd)[0] + self.potential(q)
    }
}

impl Clone for TrueModel {
    fn clone(&self) -> Self {
        Self::new(self.kind()).expect("a model that loaded once loads again")
    }
}

impl std::fmt::Debug for TrueModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "TrueModel({})", self.kind())
    }
}
