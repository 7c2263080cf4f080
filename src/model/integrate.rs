//! Fixed-step integrators over the latent state: Euler while training (as the
//! paper does), RK4 for evaluation and long rollouts, leapfrog for a
//! Hamiltonian's phase space (HGN).
use burn::tensor::Tensor;

/// Which integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Explicit Euler.
    Euler,
    /// Classical fourth-order Runge-Kutta.
    Rk4,
    /// Leapfrog (kick-drift-kick) on z = [q, p], two halves of equal width:
    /// symplectic, so a Hamiltonian flow's energy stays bounded. Only for
    /// `model.dynamics: hamiltonian` (the config refuses it elsewhere).
    Leapfrog,
}

/// One step of length `dt` of dz/dt = f(z).
pub fn step(
    f: &impl Fn(Tensor<2>) -> Tensor<2>,
    z: Tensor<2>,
    dt: f64,
    method: Integrator,
) -> Tensor<2> {
    match method {
        Integrator::Euler => z.clone().add(f(z).mul_scalar(dt)),
        Integrator::Rk4 => {
            let k1 = f(z.clone());
            let k2 = f(z.clone().add(k1.clone().mul_scalar(dt / 2.0)));
            let k3 = f(z.clone().add(k2.clone().mul_scalar(dt / 2.0)));
            let k4 = f(z.clone().add(k3.clone().mul_scalar(dt)));
            let sum = k1.add(k2.mul_scalar(2.0)).add(k3.mul_scalar(2.0)).add(k4);
            z.add(sum.mul_scalar(dt / 6.0))
        }
        Integrator::Leapfrog => {
            let d = z.dims()[1] / 2;
            let half = |z: &Tensor<2>| {
                (
                    z.clone().narrow(1, 0, d),
                    z.clone().narrow(1, d, z.dims()[1] - d),
                )
            };
            let (q, p) = half(&z);
            let (_, dp) = half(&f(z));
            let p = p.add(dp.mul_scalar(dt / 2.0));
            let (dq, _) = half(&f(Tensor::cat(vec![q.clone(), p.clone()], 1)));
            let q = q.add(dq.mul_scalar(dt));
            let (_, dp) = half(&f(Tensor::cat(vec![q.clone(), p.clone()], 1)));
            let p = p.add(dp.mul_scalar(dt / 2.0));
            Tensor::cat(vec![q, p], 1)
        }
    }
}

/// `steps` steps from `z0`: the states at times 0, dt, ..., steps dt.
pub fn rollout(
    f: &impl Fn(Tensor<2>) -> Tensor<2>,
    z0: Tensor<2>,
    dt: f64,
    steps: usize,
    method: Integrator,
) -> Vec<Tensor<2>> {
    let mut out = Vec::with_capacity(steps + 1);
    out.push(z0.clone());
    let mut z = z0;
    for _ in 0..steps {
        z = step(f, z, dt, method);
        out.push(z.clone());
    }
    out
}

/// z = [e, qdot] (qdot its last `n` columns) with qdot, a mean velocity
/// over a step of dt such as (q1 - q0) / dt, moved `by` seconds along the
/// acceleration from f: qdot + by * qddot(z). From the step's start
/// by = -dt/2: for a smooth motion q1 = q0 + dt qdot0 + dt^2/2 qddot0 +
/// O(dt^3), so the difference is off qdot0 by O(dt) and this by O(dt^2).
/// From its end, by = +dt/2.
pub fn shifted_velocity(
    f: &impl Fn(Tensor<2>) -> Tensor<2>,
    z: Tensor<2>,
    n: usize,
    by: f64,
) -> Tensor<2> {
    let [_, width] = z.dims();
    let de = width - n;
    let qdd = f(z.clone()).narrow(1, de, n);
    let e = z.clone().narrow(1, 0, de);
    let qd = z.narrow(1, de, n).add(qdd.mul_scalar(by));
    Tensor::cat(vec![e, qd], 1)
}
