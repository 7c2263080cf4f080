//! The energy-based controller: with the true closed-form model and true
//! states it swings every system up; with a small trained model the image
//! loop runs end to end and writes its files; bad tasks are refused with a
//! named error.
mod common;

use lagvae::control::{control_run, run_episode, ControlRequest, Gains, MassAt, TrueStates};
use lagvae::physics::ClosedForm;
use lagvae::run::config::ControlConfig;
use lagvae::run::config::FilterPrediction as Prediction;
use lagvae::sim::truth::TrueModel;
use lagvae::sim::Simulator;
use lagvae::system::SystemKind;
use lagvae::{run::RunDir, train::train};

#[test]
fn the_true_model_on_true_states_swings_every_system_up() {
    // The paper's three and the example double pendulum with its task's gains.
    let double: SystemKind = "double_pendulum".parse().unwrap();
    for kind in SystemKind::ALL.into_iter().chain([double]) {
        let task = ControlConfig::paper(kind);
        // The paper's gains were tuned to its learned models, whose energy
        // scale is arbitrary (M, V and g are learned up to one common
        // factor, which divides the gains). On the true cartpole, its pole
        // gains with the control held for 0.05 s limit-cycle against the
        // actuator range, so this test gives it gains for the true scale.
        let gains = match kind {
            SystemKind::Cartpole => Gains::diagonal(vec![5.0, 10.0], vec![3.0, 2.0]),
            _ => Gains::diagonal(task.kp.clone(), task.kd.clone()),
        };
        // From exactly hanging down the loop first has to leave an
        // equilibrium of the shaped potential, slowly: 200 steps.
        let steps = 200;
        let mut sim = Simulator::new(kind.spec()).unwrap();
        let ep = run_episode(
            &mut sim,
            &mut TrueStates,
            &TrueModel::new(kind).unwrap(),
            &task.start,
            &task.goal,
            &gains,
            steps,
        )
        .unwrap();
        assert_eq!(ep.states.len(), steps + 1);
        assert_eq!(ep.controls.len(), steps);
        assert!(
            ep.success,
            "{kind} did not swing up: final error {:?}, settle error {}, settle velocity {}",
            ep.final_error, ep.settle_error, ep.settle_velocity
        );
        // Started hanging down, it really went up (not a start at the goal).
        let first =
            lagvae::control::goal_error(kind.spec(), &task.start[..kind.spec().nq()], &task.goal);
        assert!(first.iter().any(|e| *e > 3.0), "{kind}: {first:?}");
    }
}

/// The true model with its potential gradient replaced by `f`.
struct WithPotentialGrad<F>(TrueModel, F);

impl<F: Fn(&TrueModel, &[f64]) -> nalgebra::DVector<f64>> lagvae::control::ControlModel
    for WithPotentialGrad<F>
{
    fn kinds(&self) -> Vec<lagvae::system::CoordKind> {
        lagvae::control::ControlModel::kinds(&self.0)
    }
    fn potential_grad(&self, e: &[f64]) -> nalgebra::DVector<f64> {
        (self.1)(&self.0, e)
    }
    fn input_matrix(&self, e: &[f64]) -> nalgebra::DMatrix<f64> {
        lagvae::control::ControlModel::input_matrix(&self.0, e)
    }
    fn mass_matrix(&self, e: &[f64]) -> nalgebra::DMatrix<f64> {
        lagvae::control::ControlModel::mass_matrix(&self.0, e)
    }
}

/// The true model with M, V and g all multiplied by `c`: the same motion,
/// which is all images can tell a learned model (it is learned up to this).
struct Scaled(TrueModel, f64);

impl lagvae::control::ControlModel for Scaled {
    fn kinds(&self) -> Vec<lagvae::system::CoordKind> {
        lagvae::control::ControlModel::kinds(&self.0)
    }
    fn potential_grad(&self, e: &[f64]) -> nalgebra::DVector<f64> {
        lagvae::control::ControlModel::potential_grad(&self.0, e) * self.1
    }
    fn input_matrix(&self, e: &[f64]) -> nalgebra::DMatrix<f64> {
        lagvae::control::ControlModel::input_matrix(&self.0, e) * self.1
    }
    fn mass_matrix(&self, e: &[f64]) -> nalgebra::DMatrix<f64> {
        lagvae::control::ControlModel::mass_matrix(&self.0, e) * self.1
    }
}

#[test]
fn auto_gains_give_the_same_controls_at_any_learned_scale() {
    // Fixed gains act divided by the scale M, V and g were learned at;
    // gains derived from M(q*) do not.
    for kind in [
        SystemKind::Pendulum,
        SystemKind::Cartpole,
        SystemKind::Acrobot,
    ] {
        let task = ControlConfig::paper(kind);
        let n = kind.spec().nq();
        let obs = lagvae::control::Observation {
            embedding: lagvae::control::embed(
                &lagvae::control::ControlModel::kinds(&TrueModel::new(kind).unwrap()),
                &vec![0.7; n],
            ),
            velocity: vec![-0.4; n],
        };
        let law = |c: f64, auto: bool| {
            let model = Scaled(TrueModel::new(kind).unwrap(), c);
            let gains = if auto {
                Gains::auto(&model, &task.goal, 3.0, 0.8)
            } else {
                Gains::diagonal(task.kp.clone(), task.kd.clone())
            };
            lagvae::control::control_law(&model, &obs, &task.goal, &gains)
        };
        let (a, b) = (law(1.0, true), law(7.5, true));
        for (x, y) in a.iter().zip(&b) {
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                "{kind}: {a:?} {b:?}"
            );
        }
        // The paper's fixed gains do depend on it (so the check above can fail).
        let (p, q) = (law(1.0, false), law(7.5, false));
        assert!(
            p.iter().zip(&q).any(|(x, y)| (x - y).abs() > 1e-3),
            "{kind}: {p:?} {q:?}"
        );
    }
}

#[test]
fn auto_gains_with_the_mass_at_the_state_impose_the_rates_there() {
    // g u = dV/dq - M (kp e + kd qdot): with MassAt::State the M of the
    // observed state, with the default the goal's; they differ off the
    // goal, and the state's is as scale-free as the goal's.
    use lagvae::control::ControlModel;
    for kind in [SystemKind::Cartpole, SystemKind::Acrobot] {
        let task = ControlConfig::paper(kind);
        let closed = ClosedForm::new(kind).unwrap();
        let n = kind.spec().nq();
        let q: Vec<f64> = (0..n).map(|i| 2.5 - 0.9 * i as f64).collect();
        let e = lagvae::control::embed(&closed.kinds(), &q);
        let obs = lagvae::control::Observation {
            embedding: e.clone(),
            velocity: vec![0.3; n],
        };
        let imposed = |model: &dyn ControlModel, at: MassAt| {
            let gains = Gains::auto(model, &task.goal, 4.0, 0.9).with_mass_at(at);
            let u = lagvae::control::control_law(model, &obs, &task.goal, &gains);
            let gu = model.input_matrix(&e) * nalgebra::DVector::from_vec(u);
            let err: Vec<f64> = (0..n)
                .map(|j| match closed.kinds()[j] {
                    lagvae::system::CoordKind::Angle => (q[j] - task.goal[j]).sin(),
                    lagvae::system::CoordKind::Position => q[j] - task.goal[j],
                })
                .collect();
            let rates = nalgebra::DVector::from_iterator(
                n,
                (0..n).map(|j| 16.0 * err[j] + 7.2 * obs.velocity[j]),
            );
            (gu, model.potential_grad(&e), rates)
        };
        let goal_mass = closed.mass_matrix(&lagvae::control::embed(&closed.kinds(), &task.goal));
        for (at, mass) in [
            (MassAt::State, closed.mass_matrix(&e)),
            (MassAt::Goal, goal_mass.clone()),
        ] {
            let (gu, dv, rates) = imposed(&closed, at);
            let want = dv - mass * rates;
            assert!(
                (&gu - &want).norm() < 1e-9 * (1.0 + want.norm()),
                "{kind} {at:?}: {gu} {want}"
            );
        }
        assert!(
            (closed.mass_matrix(&e) - goal_mass).norm() > 1e-2,
            "{kind}: M does not vary here, so the check above cannot tell the two apart"
        );
        let scaled = |c: f64| {
            let m = Scaled(TrueModel::new(kind).unwrap(), c);
            let gains = Gains::auto(&m, &task.goal, 4.0, 0.9).with_mass_at(MassAt::State);
            lagvae::control::control_law(&m, &obs, &task.goal, &gains)
        };
        let (a, b) = (scaled(1.0), scaled(7.5));
        for (x, y) in a.iter().zip(&b) {
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                "{kind}: {a:?} {b:?}"
            );
        }
    }
}

/// The paper's swing-up of `kind` on true states, 200 steps, with the
/// default auto gains derived from `model`, M taken `at`.
fn auto_swing_up(
    kind: SystemKind,
    model: &dyn lagvae::control::ControlModel,
    at: MassAt,
) -> lagvae::control::Episode {
    let task = ControlConfig::paper(kind);
    let gains = Gains::auto(
        model,
        &task.goal,
        lagvae::control::AUTO_OMEGA,
        lagvae::control::AUTO_ZETA,
    )
    .with_mass_at(at);
    let mut sim = Simulator::new(kind.spec()).unwrap();
    run_episode(
        &mut sim,
        &mut TrueStates,
        model,
        &task.start,
        &task.goal,
        &gains,
        200,
    )
    .unwrap()
}

#[test]
fn auto_gains_swing_every_true_system_up() {
    // The default frequency and damping, on true states and the true model
    // read off MuJoCo: one setting for the paper's three systems and the
    // example double pendulum (systems/double_pendulum, loaded by name).
    let double: SystemKind = "double_pendulum".parse().unwrap();
    for kind in [
        SystemKind::Pendulum,
        SystemKind::Cartpole,
        SystemKind::Acrobot,
        double,
    ] {
        // With M at the goal (the default) and M along the path.
        for at in [MassAt::Goal, MassAt::State] {
            let ep = auto_swing_up(kind, &TrueModel::new(kind).unwrap(), at);
            assert!(
                ep.success,
                "{kind} {at:?}: final error {:?}, settle error {}, settle velocity {}, clipped {}",
                ep.final_error, ep.settle_error, ep.settle_velocity, ep.clipped_steps
            );
        }
    }
}

#[test]
fn without_control_nothing_swings_up() {
    // The same loop with zero gains and no potential cancellation is the
    // uncontrolled system: it must fail the criterion (the test above can fail).
    let kind = SystemKind::Pendulum;
    let task = ControlConfig::paper(kind);
    let mut sim = Simulator::new(kind.spec()).unwrap();
    let ep = run_episode(
        &mut sim,
        &mut TrueStates,
        &WithPotentialGrad(TrueModel::new(kind).unwrap(), |_: &TrueModel, _: &[f64]| {
            nalgebra::DVector::zeros(1)
        }),
        &task.start,
        &task.goal,
        &Gains::diagonal(vec![0.0], vec![0.0]),
        200,
    )
    .unwrap();
    assert!(!ep.success);
    assert!(ep.controls.iter().all(|u| u[0] == 0.0));
}

/// A small cartpole caVAE trained briefly on a tiny data set in `dir`.
fn tiny_trained_cartpole(dir: &std::path::Path) -> RunDir {
    let data = common::tiny_dataset(&dir.join("data"), SystemKind::Cartpole, 4, 6, 3);
    let cfg = lagvae::run::config::Config::load(
        std::path::Path::new("configs/cartpole/cavae.yaml"),
        &common::tiny_model_sets(&data),
    )
    .unwrap();
    let run = RunDir::new(dir.join("run"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    run
}

#[test]
fn the_image_loop_with_a_small_trained_model_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_trained_cartpole(dir.path());
    // One start: the episode's strip, GIF and JSON, and the summary.
    let (summary, episodes) = control_run(
        &run,
        &ControlRequest {
            steps: Some(6),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(summary.starts, 1);
    assert_eq!(summary.seed, None);
    assert_eq!(episodes[0].states.len(), 7);
    assert_eq!(episodes[0].frames.len(), 7, "one rendered frame per state");
    for f in ["episode.png", "episode.gif", "episode.json", "summary.json"] {
        assert!(run.root.join("control").join(f).is_file(), "{f}");
    }
    // Every control within the actuator range, whatever the model asked.
    for u in &episodes[0].controls {
        assert!(u.iter().all(|x| x.abs() <= summary.control_limit), "{u:?}");
    }
    // Random starts: a reproducible success rate over K episodes.
    let req = ControlRequest {
        steps: Some(4),
        starts: Some(4),
        seed: 9,
        ..Default::default()
    };
    let (a, _) = control_run(&run, &req).unwrap();
    let (b, _) = control_run(&run, &req).unwrap();
    assert_eq!(a.starts, 4);
    assert_eq!(a.seed, Some(9));
    assert_eq!(a.results.len(), 4);
    let starts = |s: &lagvae::control::ControlSummary| {
        s.results
            .iter()
            .map(|r| r.start.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(starts(&a), starts(&b), "same seed, same starts");
    let ok = a.results.iter().filter(|r| r.success).count() as f64 / 4.0;
    assert_eq!(a.success_rate, ok);
    let text = std::fs::read_to_string(run.root.join("control/summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in ["success_rate", "starts", "seed", "results"] {
        assert!(v.get(key).is_some(), "summary.json lacks {key}");
    }
    assert!(v["results"][0]["final_error"].is_array());
    assert!(a.checkpoint.ends_with("best"), "{}", a.checkpoint);
    // Another checkpoint by name: its own folder, named in the summary.
    let (l, _) = control_run(
        &run,
        &ControlRequest {
            steps: Some(2),
            checkpoint: Some("latest".into()),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(l.checkpoint.ends_with("latest"), "{}", l.checkpoint);
    assert!(run.root.join("control-latest/summary.json").is_file());
    // Bad tasks: wrong lengths and non-finite values name the flag.
    let bad = |req: ControlRequest| control_run(&run, &req).unwrap_err().to_string();
    let e = bad(ControlRequest {
        checkpoint: Some("epoch-99".into()),
        ..Default::default()
    });
    assert!(e.contains("--checkpoint") && e.contains("epoch-99"), "{e}");
    let e = bad(ControlRequest {
        start: Some(vec![0.0, 1.0, 2.0]),
        ..Default::default()
    });
    assert!(e.contains("--start") && e.contains("expects 4"), "{e}");
    let e = bad(ControlRequest {
        goal: Some(vec![0.0, f64::NAN]),
        ..Default::default()
    });
    assert!(e.contains("goal") && e.contains("finite"), "{e}");
    let e = bad(ControlRequest {
        goal: Some(vec![0.0]),
        ..Default::default()
    });
    assert!(e.contains("goal") && e.contains("expects 2"), "{e}");
    let e = bad(ControlRequest {
        starts: Some(0),
        ..Default::default()
    });
    assert!(e.contains("--starts"), "{e}");
    let e = bad(ControlRequest {
        kp: Some(vec![1.0]),
        ..Default::default()
    });
    assert!(e.contains("--kp") && e.contains("2 finite gains"), "{e}");
    // Given gains are the ones used.
    let (s, _) = control_run(
        &run,
        &ControlRequest {
            steps: Some(2),
            kp: Some(vec![1.0, 2.0]),
            kd: Some(vec![0.5, 0.25]),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((s.gains.kp, s.gains.kd), (vec![1.0, 2.0], vec![0.5, 0.25]));
    assert_eq!(
        s.velocity_filter, None,
        "the paper's plain difference by default"
    );
    // A velocity filter is used and recorded; one outside its range is refused.
    for predict in [Prediction::Constant, Prediction::Learned] {
        let filter = lagvae::control::VelocityFilter(lagvae::run::config::FilterConfig {
            alpha: 0.5,
            beta: 0.1,
            predict,
        });
        let (s, eps) = control_run(
            &run,
            &ControlRequest {
                steps: Some(5),
                filter: Some(filter),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(s.velocity_filter, Some(filter));
        let observed = eps[0].observed.iter().flatten();
        assert!(observed.into_iter().all(|x| x.is_finite()), "{predict:?}");
    }
    let e = bad(ControlRequest {
        filter: Some(lagvae::control::VelocityFilter(
            lagvae::run::config::FilterConfig {
                alpha: 0.0,
                beta: 0.1,
                predict: Prediction::Constant,
            },
        )),
        ..Default::default()
    });
    assert!(e.contains("--filter"), "{e}");
    // Tuned gains: refused, naming the flag and the section, until the
    // run's config has them; then used, and --kp still overrides them.
    let tuned = |kp: Option<Vec<f64>>| ControlRequest {
        steps: Some(2),
        gains: lagvae::control::GainChoice::Tuned,
        kp,
        ..Default::default()
    };
    let e = bad(tuned(None));
    assert!(e.contains("--gains") && e.contains("control.tuned"), "{e}");
    let mut with = run.load_config().unwrap();
    let mut settings = with.control_settings().unwrap();
    settings.tuned = Some(lagvae::run::config::TunedGains {
        kp: vec![3.0, 4.0],
        kd: vec![0.3, 0.4],
        filter: None,
        note: "test".into(),
    });
    with.control = Some(settings);
    std::fs::write(run.config(), with.to_yaml()).unwrap();
    let (s, _) = control_run(&run, &tuned(None)).unwrap();
    assert_eq!((s.gains.kp, s.gains.kd), (vec![3.0, 4.0], vec![0.3, 0.4]));
    let (s, _) = control_run(&run, &tuned(Some(vec![5.0, 6.0]))).unwrap();
    assert_eq!((s.gains.kp, s.gains.kd), (vec![5.0, 6.0], vec![0.3, 0.4]));
    // A tuned section of the wrong length is a config error naming its key.
    let mut wrong = with.clone();
    wrong.control.as_mut().unwrap().tuned.as_mut().unwrap().kd = vec![1.0];
    std::fs::write(run.config(), wrong.to_yaml()).unwrap();
    let e = bad(tuned(None));
    assert!(e.contains("control.tuned.kd"), "{e}");
    // Auto gains: the defaults until the config chooses omega, zeta and a
    // filter for the model (control.auto); the flags still override them.
    let auto = |omega: Option<f64>| ControlRequest {
        steps: Some(2),
        gains: lagvae::control::GainChoice::Auto { omega, zeta: None },
        ..Default::default()
    };
    std::fs::write(run.config(), with.to_yaml()).unwrap();
    let (s, _) = control_run(&run, &auto(None)).unwrap();
    assert_eq!(s.gain_set, "auto (omega 5, zeta 0.7)");
    assert_eq!(s.velocity_filter, None);
    let filter = lagvae::run::config::FilterConfig {
        alpha: 0.3,
        beta: 0.1,
        predict: Prediction::Learned,
    };
    let mut chosen = with.clone();
    chosen.control.as_mut().unwrap().auto = Some(lagvae::run::config::AutoSettings {
        omega: 6.0,
        zeta: 1.0,
        filter: Some(filter),
        mass_at: Default::default(),
        note: "test".into(),
    });
    std::fs::write(run.config(), chosen.to_yaml()).unwrap();
    let (s, _) = control_run(&run, &auto(None)).unwrap();
    assert_eq!(s.gain_set, "auto (omega 6, zeta 1)");
    assert_eq!(s.gains.kp, vec![36.0, 36.0]);
    assert_eq!(
        s.velocity_filter,
        Some(lagvae::control::VelocityFilter(filter))
    );
    let (s, _) = control_run(&run, &auto(Some(4.0))).unwrap();
    assert_eq!(s.gain_set, "auto (omega 4, zeta 1)");
    chosen
        .control
        .as_mut()
        .unwrap()
        .auto
        .as_mut()
        .unwrap()
        .omega = -1.0;
    std::fs::write(run.config(), chosen.to_yaml()).unwrap();
    let e = bad(auto(None));
    assert!(e.contains("control.auto"), "{e}");
}

#[test]
fn the_velocity_filter_smooths_pixel_steps_and_tracks_through_the_angle_wrap() {
    let f = lagvae::control::VelocityFilter(lagvae::run::config::FilterConfig {
        alpha: 0.5,
        beta: 0.1,
        predict: lagvae::run::config::FilterPrediction::Constant,
    });
    let dt = 0.05;
    // A cart at 0.6 m/s seen through a 0.075 m pixel grid (and a pole angle
    // at 2 rad/s): the plain difference jumps between 0 and 1.5 m/s.
    let (speed, omega, px) = (0.6, 2.0, 0.075);
    let seen = |k: usize| {
        let t = k as f64 * dt;
        let r = ((0.1 + speed * t) / px).round() * px;
        let phi = 3.0 + omega * t; // crosses pi at t = 0.07 s
        (r, phi.sin().atan2(phi.cos()))
    };
    let (r0, p0) = seen(0);
    let (r1, p1) = seen(1);
    let mut q = vec![r1, p1];
    let mut v = vec![(r1 - r0) / dt, (p1 - p0) / dt];
    let (mut filtered, mut plain) = (Vec::new(), Vec::new());
    let mut prev = r1;
    for k in 2..200 {
        let (r, p) = seen(k);
        (q, v) = f.step((&q, &v), &[r, p], &[false, true], dt);
        if k >= 60 {
            filtered.push(v[0]);
            plain.push((r - prev) / dt);
            assert!((v[1] - omega).abs() < 0.05, "step {k}: pole {}", v[1]);
        }
        prev = r;
    }
    let stats = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let sd = (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        (m, sd)
    };
    let (mf, sf) = stats(&filtered);
    let (mp, sp) = stats(&plain);
    assert!(
        (mf - speed).abs() < 0.05 && (mp - speed).abs() < 0.05,
        "{mf} {mp}"
    );
    assert!(sf < sp / 3.0, "filtered sd {sf}, plain sd {sp}");
    // Outside the stable range it is refused, naming the key.
    let e = lagvae::control::VelocityFilter(lagvae::run::config::FilterConfig {
        alpha: 0.9,
        beta: 2.5,
        predict: lagvae::run::config::FilterPrediction::Constant,
    })
    .check("--filter")
    .unwrap_err()
    .to_string();
    assert!(e.contains("--filter") && e.contains("beta"), "{e}");
    assert!(f.check("--filter").is_ok());
}

#[test]
fn an_episode_whose_control_turns_non_finite_ends_as_a_failure_at_that_step() {
    // A model whose V gradient is NaN once the pendulum has moved away from
    // its start: the episode stops there, marked, instead of failing the run.
    let kind = SystemKind::Pendulum;
    let task = ControlConfig::paper(kind);
    let mut sim = Simulator::new(kind.spec()).unwrap();
    let ep = run_episode(
        &mut sim,
        &mut TrueStates,
        &WithPotentialGrad(TrueModel::new(kind).unwrap(), |t: &TrueModel, e: &[f64]| {
            let g = lagvae::control::ControlModel::potential_grad(t, e);
            // e = (cos phi, sin phi); the start is phi = 3.14.
            if e[0] > -0.99 {
                g.map(|_| f64::NAN)
            } else {
                g
            }
        }),
        &task.start,
        &task.goal,
        &Gains::diagonal(task.kp.clone(), task.kd.clone()),
        200,
    )
    .unwrap();
    let k = ep.diverged_at.expect("the control turned non-finite");
    assert!(k > 1 && k < 200, "step {k}");
    assert!(!ep.success);
    assert_eq!(ep.controls.len(), k, "one control per step before it");
    assert!(ep.controls.iter().flatten().all(|u| u.is_finite()));
}

#[test]
fn a_saved_eval_with_the_forced_response_turned_round_warns_the_controller() {
    use lagvae::eval::{orientation_warning, EvalReport, InputResponse};
    let dir = tempfile::tempdir().unwrap();
    // No report, or one that is not JSON: nothing to say.
    assert_eq!(orientation_warning(dir.path(), &[0.0, 0.0]), None);
    std::fs::write(dir.path().join("eval.json"), "not json").unwrap();
    assert_eq!(orientation_warning(dir.path(), &[0.0, 0.0]), None);
    let write = |det_learned: f64| {
        let report = EvalReport {
            system: "cartpole".into(),
            checkpoint: "x".into(),
            integrator: lagvae::model::integrate::Integrator::Rk4,
            window: 5,
            train_mse: 1e-3,
            test_mse: 1e-3,
            windows: (1, 1),
            diverged: (0, 0),
            test_breakdown: None,
            coordinates: Vec::new(),
            potential_corr: Some(1.0),
            potential_scale: Some(1.0),
            link_length_m: None,
            input_response: Some(InputResponse {
                at: vec![0.0, 0.0],
                learned: vec![vec![1.0, 0.0], vec![0.0, det_learned]],
                truth: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
                det_learned: Some(det_learned),
                det_true: Some(1.0),
                alignment: None,
            }),
            reference: None,
            horizon: None,
            horizon_true_start: None,
        };
        std::fs::write(
            dir.path().join("eval.json"),
            serde_json::to_string(&report).unwrap(),
        )
        .unwrap();
    };
    write(-0.5);
    let w = orientation_warning(dir.path(), &[0.0, 0.0]).expect("turned round: a warning");
    assert!(
        w.contains("opposite orientation") && w.contains("eval.json"),
        "{w}"
    );
    // Another goal than the one the report checked: it says nothing of it.
    assert_eq!(orientation_warning(dir.path(), &[0.5, 0.0]), None);
    write(0.5);
    assert_eq!(orientation_warning(dir.path(), &[0.0, 0.0]), None);
}

#[test]
fn the_truth_read_off_mujoco_controls_like_the_closed_form_one() {
    // Any MJCF system's true model: the same controls, and the auto-gain
    // swing-up of every paper system on true states with it.
    use lagvae::control::ControlModel;
    for kind in [
        SystemKind::Pendulum,
        SystemKind::Cartpole,
        SystemKind::Acrobot,
    ] {
        let task = ControlConfig::paper(kind);
        let closed = ClosedForm::new(kind).unwrap();
        let mujoco = TrueModel::new(kind).unwrap();
        let n = kind.spec().nq();
        for k in 0..5 {
            let q: Vec<f64> = (0..n).map(|i| 0.3 * (k + i) as f64 - 0.6).collect();
            let obs = lagvae::control::Observation {
                embedding: lagvae::control::embed(&closed.kinds(), &q),
                velocity: vec![0.2; n],
            };
            let gains = |m: &dyn ControlModel| Gains::auto(m, &task.goal, 5.0, 0.7);
            let a = lagvae::control::control_law(&closed, &obs, &task.goal, &gains(&closed));
            let b = lagvae::control::control_law(&mujoco, &obs, &task.goal, &gains(&mujoco));
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (x - y).abs() < 1e-6 * (1.0 + x.abs()),
                    "{kind}: {a:?} vs {b:?}"
                );
            }
        }
        let ep = auto_swing_up(kind, &mujoco, MassAt::Goal);
        assert!(ep.success, "{kind}: final error {:?}", ep.final_error);
    }
}

#[test]
fn the_alignment_of_a_learned_response_is_one_up_to_scale_and_not_positive_when_a_command_is_lost()
{
    use lagvae::eval::physics::alignment;
    use nalgebra::DMatrix;
    let truth = DMatrix::from_row_slice(2, 2, &[3.077, -1.154, -3.297, 2.308]);
    // Any common factor of M and g cancels: the truth times 0.4 is aligned.
    let a = alignment(&(&truth * 0.4), &truth).unwrap();
    assert!((a - 1.0).abs() < 1e-12, "{a}");
    // One input's effect reversed: some command is realised backwards.
    let mut flipped = truth.clone();
    flipped.column_mut(1).neg_mut();
    assert!(alignment(&flipped, &truth).unwrap() < 0.0);
    // The controllable cartpole-epoch27 and the constant-g fine-tune at
    // epoch 29 (results/cartpole_input_matrix.md): the second has the
    // truth's sign of det, and still loses a command.
    let e27 = DMatrix::from_row_slice(2, 2, &[4.045, -1.478, -3.351, 2.680]);
    let a27 = alignment(&e27, &truth).unwrap();
    assert!(a27 > 0.6 && a27 < 1.0, "{a27}");
    let gconst = DMatrix::from_row_slice(2, 2, &[2.92, -2.41, -0.19, 3.46]);
    assert!(gconst.determinant() > 0.0);
    assert!(alignment(&gconst, &truth).unwrap() < 0.0);
    // Not square, or singular: no alignment.
    assert!(alignment(
        &DMatrix::from_element(2, 1, 1.0),
        &DMatrix::from_element(2, 1, 1.0)
    )
    .is_none());
    assert!(alignment(&DMatrix::zeros(2, 2), &truth).is_none());
}

#[test]
fn tuning_tries_the_grid_reports_the_choice_on_other_starts_and_keeps_it_in_the_config() {
    use lagvae::control::tune::{tune, write_auto, TuneRequest};
    use lagvae::control::{GainChoice, MassAt, VelocityFilter};
    use lagvae::run::config::FilterConfig;
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_trained_cartpole(dir.path());
    let filter = FilterConfig {
        alpha: 0.6,
        beta: 0.3,
        predict: Prediction::Learned,
    };
    let req = TuneRequest {
        checkpoint: None,
        omegas: vec![4.0, 6.0],
        zetas: vec![1.0],
        filters: vec![None, Some(filter)],
        mass_ats: vec![MassAt::Goal, MassAt::State],
        starts: 3,
        steps: Some(5),
        choose_seed: 0,
        report_seed: 1,
        dir: None,
        device: Default::default(),
    };
    let s = tune(&run, &req).unwrap();
    // The grid in order: mass_at, filter, then omega, then zeta.
    let grid: Vec<(MassAt, f64, Option<FilterConfig>)> = s
        .tried
        .iter()
        .map(|t| (t.mass_at, t.omega, t.filter))
        .collect();
    let mut want = Vec::new();
    for at in [MassAt::Goal, MassAt::State] {
        for f in [None, Some(filter)] {
            for omega in [4.0, 6.0] {
                want.push((at, omega, f));
            }
        }
    }
    assert_eq!(grid, want);
    assert!(s.chosen < 8);
    assert!(run.root.join("tune/summary.json").is_file());
    // Each number is what `lagvae control` gets for the same setting and
    // starts, though tune reuses one observer for all of them.
    let control = |t: &lagvae::control::tune::Tried, seed: u64| {
        let (omega, f) = (t.omega, t.filter);
        control_run(
            &run,
            &ControlRequest {
                mass_at: Some(t.mass_at),
                steps: Some(5),
                starts: Some(3),
                seed,
                gains: GainChoice::Auto {
                    omega: Some(omega),
                    zeta: Some(1.0),
                },
                filter: f.map(VelocityFilter::from),
                dir: Some(dir.path().join("control")),
                ..Default::default()
            },
        )
        .unwrap()
        .0
    };
    for t in &s.tried {
        let c = control(t, 0);
        assert_eq!(t.success_rate, c.success_rate);
        let mut settle: Vec<f64> = c.results.iter().map(|r| r.settle_error).collect();
        settle.sort_by(f64::total_cmp);
        assert_eq!(t.median_settle_error, settle[1]);
    }
    let b = s.best().clone();
    let held = control(&b, 1);
    assert_eq!(s.held_out_success_rate, held.success_rate);
    let finals = |r: &[lagvae::control::StartResult]| {
        r.iter().map(|x| x.final_error.clone()).collect::<Vec<_>>()
    };
    assert_eq!(finals(&s.held_out), finals(&held.results));
    // Kept as control.auto, where --gains auto finds it; a second write
    // replaces it.
    let auto = s.auto_settings("lagvae tune RUN");
    write_auto(&run, &auto).unwrap();
    let kept = run.load_config().unwrap().control.unwrap().auto.unwrap();
    assert_eq!(kept, auto);
    assert!(kept.note.contains("seed 0") && kept.note.contains("held-out"));
    let mut other = auto.clone();
    other.omega = 9.0;
    other.mass_at = MassAt::State;
    write_auto(&run, &other).unwrap();
    assert_eq!(
        run.load_config().unwrap().control.unwrap().auto,
        Some(other)
    );
    let by_default = control_run(
        &run,
        &ControlRequest {
            steps: Some(2),
            gains: GainChoice::auto(),
            ..Default::default()
        },
    )
    .unwrap()
    .0;
    assert_eq!(by_default.gain_set, "auto (omega 9, zeta 1)");
    assert_eq!(by_default.gains.mass_at, MassAt::State);
    // Reporting on the starts it chose on is refused, naming the flag.
    let e = tune(
        &run,
        &TuneRequest {
            report_seed: 0,
            ..req.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--report-seed"), "{e}");
    let e = tune(
        &run,
        &TuneRequest {
            omegas: vec![],
            ..req
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--omega"), "{e}");
}
