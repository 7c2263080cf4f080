//! MuJoCo's dynamics of our MJCF files equal the reference equations of
//! docs/paper.md.
mod common;

use lagvae::physics::ClosedForm;
use lagvae::sim::Simulator;
use lagvae::system::{SystemKind, DT};

fn closed_form(kind: SystemKind) -> ClosedForm {
    ClosedForm::new(kind).expect("a paper system")
}

#[test]
fn mujoco_accelerations_equal_the_reference_equations() {
    let mut rng = common::rng(1);
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let truth = closed_form(kind);
        let mut sim = Simulator::new(spec).unwrap();
        for _ in 0..300 {
            let mut state = common::uniform(&mut rng, spec.state_dim(), 3.0);
            // Velocities up to +-6 rad/s (or m/s) and controls beyond the data's range.
            for v in &mut state[spec.nq()..] {
                *v *= 2.0;
            }
            let u = common::uniform(&mut rng, spec.control_dim(), 10.0);
            sim.set(&state, &u).unwrap();
            let got = sim.acceleration();
            let want = truth.acceleration(&state, &u);
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() < 1e-6,
                    "{kind}: state {state:?} u {u:?}: MuJoCo qacc {got:?} vs reference {want:?}"
                );
            }
        }
    }
}

#[test]
fn rollouts_match_a_fine_step_rk4_of_the_reference_equations() {
    let mut rng = common::rng(2);
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let truth = closed_form(kind);
        let mut sim = Simulator::new(spec).unwrap();
        for trial in 0..12 {
            let s0 = common::uniform(&mut rng, spec.state_dim(), 3.0);
            let u: Vec<f64> = spec.control_set[trial % spec.control_set.len()].to_vec();
            let got = sim.rollout(&s0, &u, 20).unwrap();
            let sub = 200;
            let mut s = s0.clone();
            for (t, g) in got.iter().enumerate() {
                if t > 0 {
                    for _ in 0..sub {
                        s = truth.rk4_step(&s, &u, DT / sub as f64);
                    }
                }
                let err = g
                    .iter()
                    .zip(&s)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    err < 1e-4,
                    "{kind}: frame {t} from {s0:?} u {u:?}: |MuJoCo - RK4| = {err:e}"
                );
            }
        }
    }
}

#[test]
fn energy_is_conserved_without_control() {
    let mut rng = common::rng(3);
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let truth = closed_form(kind);
        let mut sim = Simulator::new(spec).unwrap();
        let zero = vec![0.0; spec.control_dim()];
        for _ in 0..5 {
            let s0 = common::uniform(&mut rng, spec.state_dim(), 3.0);
            let e0 = truth.energy(&s0);
            // 10 s: far longer than a data-set trajectory.
            for s in sim.rollout(&s0, &zero, 200).unwrap() {
                let e = truth.energy(&s);
                assert!(
                    (e - e0).abs() < 1e-5 * (1.0 + e0.abs()),
                    "{kind}: energy drifted from {e0} to {e} (start {s0:?})"
                );
            }
        }
    }
}

#[test]
fn control_pushes_the_documented_way() {
    // Layout contract: u[0] on the first coordinate, u[1] (x 0.35 for the
    // cartpole hinge) on the second, for a system at rest.
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let truth = closed_form(kind);
        let mut sim = Simulator::new(spec).unwrap();
        let rest = vec![0.0; spec.state_dim()];
        for i in 0..spec.control_dim() {
            let mut u = vec![0.0; spec.control_dim()];
            u[i] = 1.0;
            sim.set(&rest, &u).unwrap();
            let zero = vec![0.0; spec.control_dim()];
            let base = truth.acceleration(&rest, &zero);
            let qdd: Vec<f64> = sim
                .acceleration()
                .iter()
                .zip(&base)
                .map(|(a, b)| a - b)
                .collect();
            let g = truth.input_matrix(&rest[..spec.nq()]);
            let m = truth.mass(&rest[..spec.nq()]);
            let force = &m * nalgebra::DVector::from_row_slice(&qdd);
            for j in 0..spec.nq() {
                assert!(
                    (force[j] - g[(j, i)]).abs() < 1e-9,
                    "{kind}: u[{i}] gives force {force:?}"
                );
            }
        }
    }
    let g = closed_form(SystemKind::Cartpole).input_matrix(&[0.0, 0.0]);
    assert_eq!(g[(1, 1)], 0.35);
}

#[test]
fn bad_states_and_controls_are_refused() {
    let spec = SystemKind::Pendulum.spec();
    let mut sim = Simulator::new(spec).unwrap();
    assert!(sim.set(&[0.0], &[0.0]).is_err());
    assert!(sim.set(&[f64::NAN, 0.0], &[0.0]).is_err());
    assert!(sim.set(&[0.0, 0.0], &[f64::INFINITY]).is_err());
    assert!(
        sim.set(&[0.0, 0.0], &[31.0]).is_err(),
        "beyond the actuator range"
    );
    assert!(sim.set(&[0.0, 0.0], &[0.0, 0.0]).is_err());
}

#[test]
fn mujocos_own_mass_potential_and_input_matrix_equal_the_reference_equations() {
    // What lets a system without closed-form equations be evaluated and
    // controlled: M, V, dV/dq and g read off MuJoCo (src/sim/truth.rs).
    let mut rng = common::rng(5);
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let truth = closed_form(kind);
        let mut sim = Simulator::new(spec).unwrap();
        let close = |what: &str, q: &[f64], got: &[f64], want: &[f64]| {
            for (g, w) in got.iter().zip(want) {
                assert!(
                    (g - w).abs() < 1e-6 * (1.0 + w.abs()),
                    "{kind} {what} at q {q:?}: MuJoCo {got:?} vs reference {want:?}"
                );
            }
        };
        let origin = vec![0.0; spec.nq()];
        let v0 = (sim.potential(&origin).unwrap(), truth.potential(&origin));
        for _ in 0..100 {
            let q = common::uniform(&mut rng, spec.nq(), 3.0);
            let m = sim.mass_matrix(&q).unwrap();
            close("M", &q, m.as_slice(), truth.mass(&q).as_slice());
            // V up to its constant: MuJoCo's zero is not the reference's.
            let dv = sim.potential(&q).unwrap() - v0.0;
            close("V - V(0)", &q, &[dv], &[truth.potential(&q) - v0.1]);
            let grad = sim.potential_grad(&q).unwrap();
            close(
                "dV/dq",
                &q,
                grad.as_slice(),
                truth.potential_grad(&q).as_slice(),
            );
            let g = sim.input_matrix(&q).unwrap();
            close("g", &q, g.as_slice(), truth.input_matrix(&q).as_slice());
        }
        assert!(
            sim.mass_matrix(&[0.0; 7]).is_err(),
            "a wrong-length q is refused"
        );
    }
}

#[test]
fn the_true_model_read_off_mujoco_equals_the_closed_form_one() {
    // lagvae's truth for every system (eval, figures, the true-state
    // controller, the true parts) against the paper systems' equations,
    // derivatives of M (central differences) and qddot included.
    use lagvae::sim::truth::TrueModel;
    let mut rng = common::rng(6);
    for kind in SystemKind::ALL {
        let spec = kind.spec();
        let (mujoco, closed) = (TrueModel::new(kind).unwrap(), closed_form(kind));
        assert_eq!(mujoco.kind(), kind);
        let close = |what: &str, s: &[f64], got: &[f64], want: &[f64]| {
            assert_eq!(got.len(), want.len(), "{kind} {what}");
            for (g, w) in got.iter().zip(want) {
                assert!(
                    (g - w).abs() < 1e-6 * (1.0 + w.abs()),
                    "{kind} {what} at {s:?}: MuJoCo {got:?} vs closed form {want:?}"
                );
            }
        };
        let n = spec.nq();
        let origin = vec![0.0; n];
        let rest = vec![0.0; 2 * n];
        let e0 = (mujoco.energy(&rest), closed.energy(&rest));
        for _ in 0..100 {
            let state = common::uniform(&mut rng, spec.state_dim(), 3.0);
            let u = common::uniform(&mut rng, spec.control_dim(), 10.0);
            let q = &state[..n];
            close("M", q, mujoco.mass(q).as_slice(), closed.mass(q).as_slice());
            for (k, (a, b)) in mujoco
                .mass_grad(q)
                .iter()
                .zip(closed.mass_grad(q))
                .enumerate()
            {
                close(&format!("dM/dq{k}"), q, a.as_slice(), b.as_slice());
            }
            close(
                "V - V(0)",
                q,
                &[mujoco.potential(q) - mujoco.potential(&origin)],
                &[closed.potential(q) - closed.potential(&origin)],
            );
            close(
                "dV/dq",
                q,
                mujoco.potential_grad(q).as_slice(),
                closed.potential_grad(q).as_slice(),
            );
            close(
                "g",
                q,
                mujoco.input_matrix(q).as_slice(),
                closed.input_matrix(q).as_slice(),
            );
            close(
                "qddot",
                &state,
                &mujoco.acceleration(&state, &u),
                &closed.acceleration(&state, &u),
            );
            close(
                "E - E(rest)",
                &state,
                &[mujoco.energy(&state) - e0.0],
                &[closed.energy(&state) - e0.1],
            );
        }
        assert_eq!(mujoco.mass_grad(&origin).len(), n);
        // A wrong-length q is a caller's bug: a panic naming the system.
        let e = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| mujoco.mass(&[0.0; 7])))
            .unwrap_err();
        let msg = e.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains(&format!("true model of {kind}")), "{msg}");
    }
}
