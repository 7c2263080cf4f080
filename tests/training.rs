//! Short trainings on a small generated pendulum data set: the loss falls and
//! the learned angle moves toward the truth for several seeds, and a resumed
//! run (from an epoch's end or from inside one) retraces an uninterrupted
//! one, and a fine-tuned run starts from its
//! source's weights. A model's initial weights come from its own seeded
//! generator, so these trainings may run side by side.
mod common;

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::Tensor;
use lagvae::eval::{fit_angles, learned_and_true};
use lagvae::run::config::Config;
use lagvae::run::{eval_device, load_split, new_model, RunDir, StepLog};
use lagvae::system::SystemKind;
use lagvae::train::train;
use std::path::Path;

fn config(data: &Path, seed: u64, epochs: usize) -> Config {
    let sets = [
        format!("data={}", data.display()),
        format!("train.seed={seed}"),
        format!("train.epochs={epochs}"),
        "train.batch=64".to_string(),
    ];
    Config::load(Path::new("configs/pendulum/cavae.yaml"), &sets).unwrap()
}

fn angle_error(cfg: &Config, model: &lagvae::model::CaVae) -> f64 {
    let dev = eval_device();
    let ds = load_split(cfg, "train").unwrap();
    let (l, t) = learned_and_true(model, &ds, &dev);
    fit_angles((&l[0], &t[0]), (&l[0], &t[0])).median_error
}

fn read_log(run: &RunDir) -> Vec<StepLog> {
    std::fs::read_to_string(run.metrics())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The mean loss of the first and of the last of `epochs` equal epochs.
fn first_and_last_epoch_losses(log: &[StepLog], epochs: usize) -> (f64, f64) {
    let per_epoch = log.len() / epochs;
    let mean = |e: &[StepLog]| e.iter().map(|s| s.loss).sum::<f64>() / e.len() as f64;
    (mean(&log[..per_epoch]), mean(&log[log.len() - per_epoch..]))
}

/// Two training logs step for step, to the last bit.
fn assert_same_losses(a: &[StepLog], b: &[StepLog], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: steps");
    for (x, y) in a.iter().zip(b) {
        assert_eq!(
            (x.step, x.loss, x.recon, x.kl),
            (y.step, y.loss, y.recon, y.kl),
            "{what} diverged"
        );
    }
}

/// Every float parameter's bits, in visiting order.
struct Weights(Vec<u32>);

impl ModuleVisitor for Weights {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let v = param.val().into_data().try_to_vec::<f32>().unwrap();
        self.0.extend(v.iter().map(|x| x.to_bits()));
    }
}

#[test]
fn short_trainings_learn_and_a_fine_tuned_run_starts_where_its_source_ended() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 16, 20, 5);

    let mut first_epoch_loss = f64::NAN;
    for seed in [1, 2] {
        let cfg = config(&data_dir, seed, 25);
        let run = RunDir::new(dir.path().join(format!("run-{seed}")));
        let before = {
            let dev = eval_device();
            angle_error(&cfg, &new_model(&cfg, &dev).unwrap())
        };
        let state = train(&cfg, &run, false, &mut |_| {}).unwrap();
        assert_eq!(state.epoch, 25);
        let log = read_log(&run);
        let (first, last) = first_and_last_epoch_losses(&log, 25);
        assert!(
            last < 0.5 * first,
            "seed {seed}: loss {first:.2} -> {last:.2}"
        );
        first_epoch_loss = first;
        let (_, model, _) = lagvae::run::load_model(&run, &eval_device()).unwrap();
        let after = angle_error(&cfg, &model);
        eprintln!(
            "seed {seed}: loss {first:.2} -> {last:.2}, angle error {before:.3} -> {after:.3} rad"
        );
        assert!(
            after < 0.5 * before && after < 0.15,
            "seed {seed}: angle error {before:.3} -> {after:.3} rad"
        );
    }

    // Fine-tuning: a run started from seed 2's trained weights begins where
    // that run ended, not where a fresh model does, and records the source in
    // its saved config.
    let source = RunDir::new(dir.path().join("run-2"));
    let tuned = RunDir::new(dir.path().join("tuned"));
    let mut cfg = config(&data_dir, 2, 1);
    cfg.train.init_from = Some(source.best());
    train(&cfg, &tuned, false, &mut |_| {}).unwrap();
    let log = read_log(&tuned);
    let mean = log.iter().map(|s| s.loss).sum::<f64>() / log.len() as f64;
    assert!(
        mean < 0.5 * first_epoch_loss,
        "fine-tuned epoch 0 loss {mean:.2}, a fresh run's {first_epoch_loss:.2}"
    );
    assert_eq!(
        tuned.load_config().unwrap().train.init_from,
        Some(source.best())
    );
    // A missing folder, or weights of another shape, are refused by key.
    for (from, width) in [(dir.path().join("nowhere"), 300), (source.best(), 16)] {
        let mut cfg = config(&data_dir, 2, 1);
        cfg.model.encoder_hidden = width;
        cfg.train.init_from = Some(from.clone());
        let out = RunDir::new(dir.path().join(format!("bad-{width}")));
        let err = train(&cfg, &out, false, &mut |_| {})
            .expect_err("a bad init_from must be refused")
            .to_string();
        assert!(err.contains("train.init_from"), "{}: {err}", from.display());
    }
}

#[test]
fn a_resumed_run_retraces_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 16, 20, 5);

    // Resume: 2 epochs straight vs 1 epoch, stop, then resume to 2.
    let straight = RunDir::new(dir.path().join("straight"));
    let straight_state = train(&config(&data_dir, 3, 2), &straight, false, &mut |_| {}).unwrap();
    let split = RunDir::new(dir.path().join("split"));
    train(&config(&data_dir, 3, 1), &split, false, &mut |_| {}).unwrap();
    assert!(
        train(&config(&data_dir, 3, 2), &split, false, &mut |_| {}).is_err(),
        "a second fresh start must be refused"
    );
    let resumed = train(&config(&data_dir, 3, 2), &split, true, &mut |_| {}).unwrap();
    // Resumed on the machine that started it: named once.
    assert_eq!(resumed.machines, [lagvae::platform::host::describe()]);
    let a = read_log(&straight);
    assert_same_losses(&a, &read_log(&split), "resumed run");
    // Killed inside an epoch: with a checkpoint after every batch, a run
    // stopped halfway through its second epoch resumes at the next batch and
    // retraces the straight run: the same losses, best epoch and weights.
    let per_epoch = a.len() / 2;
    assert!(per_epoch >= 2, "{per_epoch} batches an epoch");
    let mut often = config(&data_dir, 3, 2);
    often.train.checkpoint_minutes = Some(0.0);
    let mid = RunDir::new(dir.path().join("mid"));
    let kill_after = (per_epoch + per_epoch / 2) as u64;
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&often, &mid, false, &mut |s| {
            if s.step == kill_after {
                panic!("killed after step {kill_after}")
            }
        })
    }));
    assert!(killed.is_err());
    let at = lagvae::run::checkpoint::load_state(&mid.latest()).unwrap();
    assert_eq!(
        (at.epoch, at.batch, at.step),
        (1, (per_epoch / 2 + 1) as u64, kill_after + 1)
    );
    // A budget that ends before the stopped epoch is refused, not taken as
    // met, and the checkpoint is left as it was.
    let mut short = often.clone();
    short.train.epochs = 1;
    let err = train(&short, &mid, true, &mut |_| {})
        .expect_err("a budget below the checkpoint's epoch")
        .to_string();
    assert!(
        err.contains("train.epochs") && err.contains("finished 1 epoch(s) and"),
        "{err}"
    );
    assert_eq!(
        lagvae::run::checkpoint::load_state(&mid.latest())
            .unwrap()
            .step,
        at.step
    );
    let done = train(&often, &mid, true, &mut |_| {}).unwrap();
    assert_eq!(
        (done.epoch, done.batch, done.step, done.best_epoch),
        (2, 0, straight_state.step, straight_state.best_epoch)
    );
    assert_eq!(done.best_loss.to_bits(), straight_state.best_loss.to_bits());
    assert_same_losses(&a, &read_log(&mid), "run resumed mid-epoch");
    // The files hold random parameter ids, so the weights are compared.
    for which in [RunDir::latest, RunDir::best] {
        let weights = |r: &RunDir| {
            let fresh = new_model(&often, &eval_device()).unwrap();
            let (m, _, _) = lagvae::run::checkpoint::load(&which(r), fresh, None).unwrap();
            let mut all = Weights(Vec::new());
            m.visit(&mut all);
            all.0
        };
        let (w, v) = (weights(&straight), weights(&mid));
        assert!(!w.is_empty() && w == v, "weights differ");
    }

    // Learning rates of epochs not yet run may change on resume; those of
    // epochs already run may not.
    let mut later = config(&data_dir, 3, 3);
    later.train.lr_steps = vec![(2, 5e-4)];
    train(&later, &split, true, &mut |_| {}).unwrap();
    let log = read_log(&split);
    assert!(log
        .iter()
        .all(|s| s.lr == if s.epoch >= 2 { 5e-4 } else { 1e-3 }));
    let mut past = config(&data_dir, 3, 4);
    past.train.lr_steps = vec![(1, 5e-4)];
    assert!(train(&past, &split, true, &mut |_| {}).is_err());
    // The controller's settings play no part in training: they may change.
    let mut controlled = config(&data_dir, 3, 4);
    controlled.train.lr_steps = vec![(2, 5e-4)];
    let mut task = lagvae::run::config::ControlConfig::paper(lagvae::system::SystemKind::Pendulum);
    task.kp = vec![9.0];
    controlled.control = Some(task);
    train(&controlled, &split, true, &mut |_| {}).unwrap();
    // A changed config cannot resume the run.
    let mut other = config(&data_dir, 3, 3);
    other.train.lr = 5e-4;
    assert!(train(&other, &split, true, &mut |_| {}).is_err());
}

#[test]
fn a_diverging_run_stops_and_its_last_checkpoint_loads() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 16, 20, 5);

    // A diverging run stops with the step and the loss term, and its last
    // good checkpoint still loads.
    let wild = RunDir::new(dir.path().join("wild"));
    let mut cfg = config(&data_dir, 4, 30);
    cfg.train.lr_steps = vec![(1, 1e12)];
    let err = train(&cfg, &wild, false, &mut |_| {})
        .expect_err("lr 1e12 must diverge")
        .to_string();
    assert!(
        err.contains("loss term") && err.contains("at step"),
        "{err}"
    );
    let (_, _, st) = lagvae::run::checkpoint::load(
        &wild.latest(),
        new_model(&cfg, &eval_device()).unwrap(),
        None,
    )
    .unwrap();
    assert!(st.epoch >= 1);
}

/// A tiny data set of `system` in `dir`/data (`(trajectories, frames,
/// seed)`), the config layers of `variant` and the tiny model's overrides
/// on that data.
fn tiny_variant(
    dir: &Path,
    system: SystemKind,
    variant: &str,
    (trajectories, frames, seed): (usize, usize, u64),
) -> (Vec<std::path::PathBuf>, Vec<String>) {
    let data = common::tiny_dataset(&dir.join("data"), system, trajectories, frames, seed);
    let layers = Config::variant_layers(Path::new("configs"), system.name(), variant).unwrap();
    (layers, common::tiny_model_sets(&data))
}

#[test]
fn a_short_hgn_training_lowers_the_loss() {
    // The HGN baseline (configs/variants/hgn.yaml): frame-pair encoder,
    // learned Hamiltonian under leapfrog, whole-image decoder.
    let dir = tempfile::tempdir().unwrap();
    let (layers, mut sets) = tiny_variant(dir.path(), SystemKind::Pendulum, "hgn", (8, 8, 4));
    sets.extend(["train.epochs=4".into(), "train.batch=16".into()]);
    let cfg = Config::load_layers(&layers, &sets).unwrap();
    assert_eq!(
        cfg.train.integrator,
        lagvae::model::integrate::Integrator::Leapfrog
    );
    let run = RunDir::new(dir.path().join("run"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    let log = read_log(&run);
    let (first, last) = first_and_last_epoch_losses(&log, 4);
    assert!(last < first, "epoch losses {first} -> {last}");
    // No Lagrangian, no coordinates: eval scores it on the same windows.
    let report = lagvae::eval::evaluate(&run, None).unwrap();
    assert!(report.test_mse.is_finite() && report.potential_corr.is_none());
    // The leapfrog belongs to the Hamiltonian: elsewhere it is refused.
    let base = Config::variant_layers(Path::new("configs"), "pendulum", "cavae").unwrap();
    let e = Config::load_layers(&base, &["train.integrator=leapfrog".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("train.integrator") && e.contains("hamiltonian"),
        "{e}"
    );
}

#[test]
fn a_constant_input_matrix_is_one_matrix_it_trains_and_its_checkpoint_loads() {
    // model.input_matrix: constant (joint motors: g does not depend on q).
    use lagvae::model::lagrangian::{InputMatrix, LagrangianParts};
    let dir = tempfile::tempdir().unwrap();
    let (layers, mut sets) = tiny_variant(dir.path(), SystemKind::Cartpole, "cavae", (8, 8, 4));
    sets.extend([
        "train.epochs=3".into(),
        "train.batch=16".into(),
        "model.input_matrix=constant".into(),
    ]);
    let cfg = Config::load_layers(&layers, &sets).unwrap();
    let dev = eval_device();
    let fresh = new_model(&cfg, &dev).unwrap();
    let g = |m: &lagvae::model::CaVae, e: [f32; 3]| {
        let e = Tensor::<2>::from_data(burn::tensor::TensorData::new(e.to_vec(), [1, 3]), &dev);
        let p = m.parts().expect("Lagrangian");
        assert_eq!(p.input_kind(), InputMatrix::Constant);
        p.input_matrix(e).into_data().try_to_vec::<f32>().unwrap()
    };
    // The g net at the origin: what the learned g(q) of the same weights
    // gives at q = 0, e = (r, cos phi, sin phi) = (0, 1, 0).
    let start = g(&fresh, [0.3, 1.0, 0.0]);
    assert_eq!(start, g(&fresh, [-0.8, -0.6, 0.8]));
    let mut learned_sets = sets.clone();
    learned_sets.push("model.input_matrix=learned".into());
    let learned = new_model(&Config::load_layers(&layers, &learned_sets).unwrap(), &dev).unwrap();
    let at = |e: [f32; 3]| {
        let e = Tensor::<2>::from_data(burn::tensor::TensorData::new(e.to_vec(), [1, 3]), &dev);
        let p = learned.parts().expect("Lagrangian");
        p.input_matrix(e).into_data().try_to_vec::<f32>().unwrap()
    };
    assert_eq!(start, at([0.0, 1.0, 0.0]));
    assert_ne!(start, at([1.0, 1.0, 1.0]));
    let run = RunDir::new(dir.path().join("run"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    let log = read_log(&run);
    let (first, last) = first_and_last_epoch_losses(&log, 3);
    assert!(last < first, "epoch losses {first} -> {last}");
    // The trained checkpoint: one g, trained, the same at any q.
    let (_, model, _) = lagvae::run::load_model(&run, &dev).unwrap();
    let (a, b) = (g(&model, [0.3, 1.0, 0.0]), g(&model, [-0.8, -0.6, 0.8]));
    assert_eq!(a, b);
    assert_ne!(a, start);
    // Evaluated like any Lagrangian model, its forced response included.
    let report = lagvae::eval::evaluate(&run, None).unwrap();
    assert!(report.input_response.is_some());
    // Only the Lagrangian has a g.
    let mut bad = sets.clone();
    bad.push("model.dynamics=mlp".into());
    let e = Config::load_layers(&layers, &bad).unwrap_err().to_string();
    assert!(e.contains("model.input_matrix"), "{e}");
}

fn floats(d: burn::tensor::TensorData) -> Vec<f32> {
    d.try_to_vec::<f32>().unwrap()
}

#[test]
fn an_ignorable_coordinate_is_hidden_from_m_and_v() {
    // model.ignorable: [r] (a flat track): M, V and g do not depend on r,
    // and their derivatives along r are zero.
    use lagvae::model::lagrangian::LagrangianParts;
    let dir = tempfile::tempdir().unwrap();
    let (layers, plain_sets) = tiny_variant(dir.path(), SystemKind::Cartpole, "cavae", (4, 6, 3));
    let mut sets = plain_sets.clone();
    sets.push("model.ignorable=[r]".into());
    let cfg = Config::load_layers(&layers, &sets).unwrap();
    let dev = eval_device();
    let model = new_model(&cfg, &dev).unwrap();
    let emb = model.embedding();
    let p = model.parts().expect("Lagrangian");
    let at = |r: f32| {
        let q = Tensor::<2>::from_data(burn::tensor::TensorData::new(vec![r, 0.7], [1, 2]), &dev);
        let e = emb.embed(q);
        let t = emb.tangents(e.clone());
        let (m, dm) = p.mass_jvp(e.clone(), t.clone());
        let (v, dv) = p.potential_jvp(e.clone(), t);
        let g = p.input_matrix(e);
        (
            floats(m.into_data()),
            floats(dm.into_data()),
            floats(v.into_data()),
            floats(dv.into_data()),
            floats(g.into_data()),
        )
    };
    let (a, b) = (at(-1.5), at(0.9));
    assert_eq!(a, b, "nothing depends on r");
    // dM/dr and dV/dr (the first tangent) are zero; along phi they are not.
    let (_, dm, _, dv, _) = a;
    let half = dm.len() / 2;
    assert!(dm[..half].iter().all(|&x| x == 0.0), "{dm:?}");
    assert!(dm[half..].iter().any(|&x| x != 0.0));
    assert_eq!(dv[0], 0.0);
    assert_ne!(dv[1], 0.0);
    // Without it, M and V see r.
    let plain = new_model(&Config::load_layers(&layers, &plain_sets).unwrap(), &dev).unwrap();
    let q = |r: f32| {
        let q = Tensor::<2>::from_data(burn::tensor::TensorData::new(vec![r, 0.7], [1, 2]), &dev);
        floats(
            plain
                .parts()
                .unwrap()
                .potential(plain.embedding().embed(q))
                .into_data(),
        )
    };
    assert_ne!(q(-1.5), q(0.9));
    // A name the system lacks, and a model without M and V, are refused.
    let mut bad = plain_sets.clone();
    bad.push("model.ignorable=[x]".into());
    let e = Config::load_layers(&layers, &bad).unwrap_err().to_string();
    assert!(
        e.contains("model.ignorable") && e.contains("no coordinate x"),
        "{e}"
    );
    let mut mlp = sets.clone();
    mlp.push("model.dynamics=mlp".into());
    let e = Config::load_layers(&layers, &mlp).unwrap_err().to_string();
    assert!(e.contains("model.ignorable"), "{e}");
}

#[test]
fn the_corrected_start_velocity_moves_the_difference_back_half_a_step_of_the_learned_acceleration()
{
    use lagvae::model::integrate::Integrator;
    let dir = tempfile::tempdir().unwrap();
    let (layers, sets) = tiny_variant(dir.path(), SystemKind::Cartpole, "cavae", (4, 6, 3));
    let dev = eval_device();
    let plain = new_model(&Config::load_layers(&layers, &sets).unwrap(), &dev).unwrap();
    let mut corrected_sets = sets.clone();
    corrected_sets.push("model.start_velocity=corrected".into());
    let cfg = Config::load_layers(&layers, &corrected_sets).unwrap();
    // The same seed: the same weights.
    let corrected = new_model(&cfg, &dev).unwrap();
    let test = load_split(&cfg, "test").unwrap();
    let frame = |t: usize| test_frame(&test, 1, t, &dev);
    let u = Tensor::<2>::from_data(
        burn::tensor::TensorData::new(vec![1.0f32, -0.5], [1, 2]),
        &dev,
    );
    let start = |m: &lagvae::model::CaVae| {
        let (z, _) = m.initial_state::<rand_chacha::ChaCha8Rng>(frame(3), frame(4), &u, None);
        z
    };
    let z = start(&plain);
    // One Euler step of 0.05 s: its velocity change over dt is the
    // learned acceleration at z.
    let z1 = floats(
        plain
            .rollout(z.clone(), u.clone(), 1, Integrator::Euler)
            .pop()
            .unwrap()
            .into_data(),
    );
    let (z, zc) = (floats(z.into_data()), floats(start(&corrected).into_data()));
    let de = plain.embedding().dim();
    assert_eq!(zc[..de], z[..de], "the embedding is the encoder's");
    for k in de..z.len() {
        let want = z[k] - (z1[k] - z[k]) / 2.0;
        assert!(
            (zc[k] - want).abs() < 1e-4 * (1.0 + want.abs()),
            "{k}: {} vs {want}",
            zc[k]
        );
        assert_ne!(zc[k], z[k]);
    }
    // HGN reads no two-frame velocity.
    let mut hgn = corrected_sets;
    hgn.extend(
        [
            "model.encoder=hgn",
            "model.decoder=mlp",
            "model.dynamics=hamiltonian",
        ]
        .map(String::from),
    );
    let e = Config::load_layers(&layers, &hgn).unwrap_err().to_string();
    assert!(e.contains("model.start_velocity"), "{e}");
}

#[test]
fn every_kth_epoch_is_kept_and_eval_reads_a_checkpoint_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 8, 8, 6);
    let mut cfg = config(&data, 0, 3);
    cfg.train.keep_every = Some(2);
    let run = RunDir::new(dir.path().join("run"));
    train(&cfg, &run, false, &mut |_| {}).unwrap();
    let kept: Vec<bool> = (1..=3)
        .map(|e| lagvae::run::checkpoint::exists(&run.kept(e)))
        .collect();
    assert_eq!(kept, [false, true, false]);
    let opts = |name: &str| lagvae::eval::EvalOptions {
        checkpoint: Some(name.into()),
        horizon_steps: Some(0),
        ..Default::default()
    };
    let at2 = lagvae::eval::evaluate_with(&run, &opts("epoch-2"), &eval_device()).unwrap();
    assert!(at2.checkpoint.ends_with("epoch-2"), "{}", at2.checkpoint);
    assert!(at2.horizon.is_none());
    let latest = lagvae::eval::evaluate_with(&run, &opts("latest"), &eval_device()).unwrap();
    assert_ne!(
        at2.test_mse, latest.test_mse,
        "epoch 2's weights, not epoch 3's"
    );
    let e = lagvae::eval::evaluate_with(&run, &opts("epoch-7"), &eval_device())
        .unwrap_err()
        .to_string();
    assert!(e.contains("--checkpoint") && e.contains("epoch-7"), "{e}");
    // Windows of another length than training's, for the paper's 5 frames.
    let with_window = |w: usize| lagvae::eval::EvalOptions {
        window: Some(w),
        ..opts("latest")
    };
    let short = lagvae::eval::evaluate_with(&run, &with_window(2), &eval_device()).unwrap();
    assert_eq!(short.window, 2);
    assert_ne!(latest.window, 2);
    assert_ne!(short.test_mse, latest.test_mse);
    let e = lagvae::eval::evaluate_with(&run, &with_window(1), &eval_device())
        .unwrap_err()
        .to_string();
    assert!(e.contains("--window"), "{e}");
    // Keeping epochs is no part of what was trained: a resume may change it.
    cfg.train.keep_every = None;
    cfg.train.epochs = 4;
    train(&cfg, &run, true, &mut |_| {}).unwrap();
}

/// Frame t of test trajectory n under control 0, as a row [1, C*H*W].
fn test_frame(
    test: &lagvae::data::DataSet,
    n: usize,
    t: usize,
    dev: &burn::tensor::Device,
) -> Tensor<2> {
    let v: Vec<f32> = (test.image(0, n, t).iter())
        .map(|&x| x as f32 / 255.0)
        .collect();
    let px = v.len();
    Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [1, px]), dev)
}

/// Per entry of z = [e(q), qdot] over the test trajectories of `data`
/// (frames 10 and 11): the largest gap between the encoder's start and the
/// true start of `eval` report `r`, and the mean size of the true entry.
fn true_start_gaps(
    run: &RunDir,
    r: &lagvae::eval::EvalReport,
    data: &Path,
) -> (Vec<f64>, Vec<f64>) {
    use lagvae::eval::true_start_state;
    let dev = eval_device();
    let (mut cfg, model, _) = lagvae::run::load_model_at(run, None, &dev).unwrap();
    cfg.data = data.to_path_buf();
    let test = load_split(&cfg, "test").unwrap();
    let spec = test.spec();
    let (mut gap, mut size) = (Vec::new(), Vec::new());
    for n in 0..test.n_traj {
        let frame = |t: usize| test_frame(&test, n, t, &dev);
        // Mid-trajectory frames, where things move.
        let u = Tensor::<2>::zeros([1, spec.control_dim()], &dev);
        let (z, _) = model.initial_state::<rand_chacha::ChaCha8Rng>(frame(10), frame(11), &u, None);
        let z: Vec<f32> = z.try_into_vec_as::<f32>().unwrap();
        let state =
            |t: usize| -> Vec<f64> { test.state(0, n, t).iter().map(|&x| x as f64).collect() };
        // The true coordinates' difference, moved as the model moves its
        // own (start_velocity).
        let zt = true_start_state(spec, &r.coordinates, &state(10), &state(11));
        let zt = Tensor::<2>::from_data(
            burn::tensor::TensorData::new(zt.clone(), [1, zt.len()]),
            &dev,
        );
        let zt: Vec<f32> = model.start_state(zt, &u).try_into_vec_as::<f32>().unwrap();
        assert_eq!(z.len(), zt.len());
        gap.resize(z.len(), 0.0);
        size.resize(z.len(), 0.0);
        for k in 0..z.len() {
            gap[k] = f64::max(gap[k], (z[k] - zt[k]).abs() as f64);
            size[k] += zt[k].abs() as f64 / test.n_traj as f64;
        }
    }
    (gap, size)
}

#[test]
fn the_pretrained_pendulums_true_start_is_its_encoders_to_its_coordinate_error() {
    use lagvae::eval::{evaluate_with, EvalOptions, StartKind};
    let dir = tempfile::tempdir().unwrap();
    let data = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 6, 20, 9);
    let run = RunDir::new("pretrained/pendulum");
    let dev = eval_device();
    let opts = EvalOptions {
        horizon_steps: Some(20),
        true_start: true,
        ..common::eval_on(&data)
    };
    let r = evaluate_with(&run, &opts, &dev).unwrap();
    let (frames, truth) = (
        r.horizon.clone().unwrap(),
        r.horizon_true_start.clone().unwrap(),
    );
    assert_eq!(frames.start, StartKind::Frames);
    assert_eq!(truth.start, StartKind::TrueCoordinates);
    assert_eq!(frames.all.rollouts, truth.all.rollouts);
    assert_eq!(truth.steps, 20);
    // The state it starts from is the encoder's, up to the encoder's error
    // (median 0.0024 rad on this model): a wrong sign, offset or velocity
    // convention would be far off.
    let (gap, size) = true_start_gaps(&run, &r, &data);
    // (cos, sin) to 0.03; the angular velocity (a difference over 0.05 s)
    // to a fifth of its mean size, which is well away from zero.
    assert!(size[2] > 1.0, "mean |phidot| {}", size[2]);
    assert!(
        gap[0] < 0.03 && gap[1] < 0.03 && gap[2] < 0.2 * size[2],
        "gaps {gap:?}, mean sizes {size:?}"
    );
    // Without the long rollouts there is nothing to start: refused, naming
    // the flag.
    let none = EvalOptions {
        horizon_steps: Some(0),
        ..opts
    };
    let e = evaluate_with(&run, &none, &dev).unwrap_err().to_string();
    assert!(e.contains("--true-start"), "{e}");
}

#[test]
fn the_two_dof_pretrained_models_true_starts_are_their_encoders_to_their_coordinate_error() {
    // Measured: embeddings within 0.022, velocities within 23 % of their
    // mean size (the cart's, from a position error of 0.019 m over 0.05 s).
    for kind in [SystemKind::Cartpole, SystemKind::Acrobot] {
        let dir = tempfile::tempdir().unwrap();
        let data = common::tiny_dataset(&dir.path().join("data"), kind, 6, 20, 9);
        let run = RunDir::new(format!("pretrained/{kind}"));
        let opts = lagvae::eval::EvalOptions {
            horizon_steps: Some(0),
            ..common::eval_on(&data)
        };
        let r = lagvae::eval::evaluate_with(&run, &opts, &eval_device()).unwrap();
        let (gap, size) = true_start_gaps(&run, &r, &data);
        let d = gap.len() - kind.spec().nq();
        for k in 0..gap.len() {
            let tol = if k < d { 0.05 } else { 0.35 * size[k] };
            assert!(
                size[k] > 0.3 && gap[k] < tol,
                "{kind}: entry {k}: gaps {gap:?}, mean sizes {size:?}"
            );
        }
    }
}

#[test]
fn a_frozen_part_keeps_its_weights_and_the_others_train() {
    use lagvae::model::Part;
    let dir = tempfile::tempdir().unwrap();
    let data = common::tiny_dataset(&dir.path().join("data"), SystemKind::Pendulum, 8, 8, 6);
    let cfg = config(&data, 0, 1);
    let start = RunDir::new(dir.path().join("start"));
    train(&cfg, &start, false, &mut |_| {}).unwrap();
    let load = |run: &RunDir| {
        let m = new_model(&cfg, &eval_device()).unwrap();
        lagvae::run::checkpoint::load(&run.latest(), m, None)
            .unwrap()
            .0
    };
    let bits = |m: &lagvae::model::CaVae, part: Part| {
        // A part's weights, read through the ids part_ids gives.
        let ids: std::collections::HashSet<_> = m.part_ids(part).into_iter().collect();
        struct Of<'a>(
            &'a std::collections::HashSet<burn::module::ParamId>,
            Vec<u32>,
        );
        impl ModuleVisitor for Of<'_> {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                if self.0.contains(&p.id) {
                    let v = p.val().into_data().try_to_vec::<f32>().unwrap();
                    self.1.extend(v.iter().map(|x| x.to_bits()));
                }
            }
        }
        let mut of = Of(&ids, Vec::new());
        m.visit(&mut of);
        of.1
    };
    let before = load(&start);
    // The three parts hold every parameter, once.
    let mut all = Weights(Vec::new());
    before.visit(&mut all);
    let parts: usize = [Part::Encoder, Part::Decoder, Part::Dynamics]
        .iter()
        .map(|&p| bits(&before, p).len())
        .sum();
    assert_eq!(parts, all.0.len());
    assert_eq!(
        before.trainable_ids(&[]).len(),
        common::parameters(&before, None).len()
    );
    for frozen in [Part::Dynamics, Part::Encoder] {
        let mut c = cfg.clone();
        c.train.init_from = Some(start.latest());
        c.train.freeze = vec![frozen];
        let run = RunDir::new(dir.path().join(format!("{frozen:?}")));
        train(&c, &run, false, &mut |_| {}).unwrap();
        let after = load(&run);
        for part in [Part::Encoder, Part::Decoder, Part::Dynamics] {
            let same = bits(&before, part) == bits(&after, part);
            assert_eq!(same, part == frozen, "{frozen:?} frozen: {part:?}");
        }
    }
    // g alone, inside the dynamics: it stays, M and V train.
    let g: std::collections::HashSet<_> = before.part_ids(Part::InputMatrix).into_iter().collect();
    let dynamics: std::collections::HashSet<_> =
        before.part_ids(Part::Dynamics).into_iter().collect();
    assert!(!g.is_empty() && g.is_subset(&dynamics) && g.len() < dynamics.len());
    assert_eq!(
        before.trainable_ids(&[Part::InputMatrix]).len(),
        before.trainable_ids(&[]).len() - g.len()
    );
    let mut c = cfg.clone();
    c.train.init_from = Some(start.latest());
    c.train.freeze = vec![Part::InputMatrix];
    let run = RunDir::new(dir.path().join("input_matrix"));
    train(&c, &run, false, &mut |_| {}).unwrap();
    let after = load(&run);
    assert_eq!(
        bits(&before, Part::InputMatrix),
        bits(&after, Part::InputMatrix)
    );
    for part in [Part::Encoder, Part::Decoder, Part::Dynamics] {
        assert_ne!(bits(&before, part), bits(&after, part), "{part:?}");
    }
    let mut all3 = cfg.clone();
    all3.train.freeze = vec![Part::Encoder, Part::Dynamics, Part::Decoder];
    let e = all3.validate().unwrap_err().to_string();
    assert!(e.contains("train.freeze"), "{e}");
    let mut mlp = cfg.clone();
    mlp.model.dynamics = lagvae::model::DynamicsKind::Mlp;
    mlp.train.freeze = vec![Part::InputMatrix];
    let e = mlp.validate().unwrap_err().to_string();
    assert!(
        e.contains("train.freeze") && e.contains("lagrangian"),
        "{e}"
    );
}
