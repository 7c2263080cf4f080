//! The true M(q), V(q) and g(q) of a system read off MuJoCo itself, for any
//! MJCF model: the mass matrix from `mj_fullM`, the potential from
//! `mj_energyPos`, its gradient as the bias force at rest, and g(q) as the
//! joint force per unit of each control. For the three paper systems the
//! closed-form equations (`src/physics.rs`) are the oracle these must match
//! (`tests/physics.rs`).
use super::Simulator;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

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
