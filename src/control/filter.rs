//! The alpha-beta filter that turns successive encodings into velocities.
use crate::run::config::FilterConfig;

/// An alpha-beta filter of the encoded coordinates, for the velocities:
/// each frame the track is predicted one step (at constant velocity, or by
/// the learned dynamics), and the residual r of the encoding against the
/// prediction corrects it, q += alpha r and qdot += beta r / dt. The paper's plain difference of successive
/// encodings turns an encoder's one-pixel steps (a hard-edged 9-pixel cart
/// moves in steps of 0.075 m) into velocity spikes of 1.5 m/s that the
/// derivative gain amplifies; the filter trades them for a short lag.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct VelocityFilter(pub FilterConfig);

impl From<FilterConfig> for VelocityFilter {
    fn from(c: FilterConfig) -> Self {
        Self(c)
    }
}

impl VelocityFilter {
    /// Refuses values outside the stable range, naming `key`.
    pub fn check(&self, key: &str) -> crate::error::Result<()> {
        self.0.check(key)
    }

    /// One update of the track (q, qdot) by a measurement of q taken `dt`
    /// after it, predicting at constant velocity.
    pub fn step(
        &self,
        (q, v): (&[f64], &[f64]),
        measured: &[f64],
        angle: &[bool],
        dt: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let predicted: Vec<f64> = q.iter().zip(v).map(|(q, v)| q + v * dt).collect();
        self.correct((&predicted, v), measured, angle, dt)
    }

    /// The correction of a predicted track (q, qdot) by a measurement of q;
    /// residuals of angles (`angle[j]`) are wrapped to (-pi, pi].
    pub fn correct(
        &self,
        (q, v): (&[f64], &[f64]),
        measured: &[f64],
        angle: &[bool],
        dt: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut q1 = Vec::with_capacity(q.len());
        let mut v1 = Vec::with_capacity(q.len());
        for j in 0..q.len() {
            let d = measured[j] - q[j];
            let r = if angle[j] { d.sin().atan2(d.cos()) } else { d };
            q1.push(q[j] + self.0.alpha * r);
            v1.push(v[j] + self.0.beta * r / dt);
        }
        (q1, v1)
    }
}
