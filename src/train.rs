//! The training loop: Adam on the ELBO over homogeneous-control batches of
//! windows, with a metrics log, atomic checkpoints (latest and best) and exact
//! resumption (the data order and latent samples are functions of the seed,
//! the epoch and the step, so a resumed run retraces an uninterrupted one).
use crate::data::windows::{batch_tensors, epoch_batches};
use crate::error::{Error, Result};
use crate::model::CaVae;
use crate::run::checkpoint::{self, TrainState};
use crate::run::config::Config;
use crate::run::{load_split, new_model, RunDir, StepLog};
use burn::optim::{AdamConfig, GradientsParams};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// The RNG of step `step`'s latent samples.
pub fn step_rng(seed: u64, step: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6c61_6776_6165);
    rng.set_stream(step);
    rng
}

/// Trains `cfg` in `run`, from scratch or (`resume`) from its latest
/// checkpoint, starting afresh when `resume` finds none (what sweeps want;
/// `lagvae train --resume` refuses that case itself); calls `on_step` after
/// every step. Returns the final state.
pub fn train(
    cfg: &Config,
    run: &RunDir,
    resume: bool,
    on_step: &mut (dyn FnMut(&StepLog) + Send),
) -> Result<TrainState> {
    train_observed(cfg, run, resume, on_step, &mut |_, _| {})
}

/// [`train`] that also hands the model to `on_epoch(epoch, model)` after
/// each epoch's checkpoint (for inspection: figures, viewers). Runs on its
/// own pool of `train.threads` compute threads (0: the calling pool's, by
/// default every core), so trainings with different counts can share a
/// process.
pub fn train_observed(
    cfg: &Config,
    run: &RunDir,
    resume: bool,
    on_step: &mut (dyn FnMut(&StepLog) + Send),
    on_epoch: &mut (dyn FnMut(u64, &CaVae) + Send),
) -> Result<TrainState> {
    let threads = cfg.train.threads;
    if threads == 0 || threads == rayon::current_num_threads() {
        return train_here(cfg, run, resume, on_step, on_epoch);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid("train.threads", format!("{threads} threads: {e}")))?;
    pool.install(|| train_here(cfg, run, resume, on_step, on_epoch))
}

/// [`train_observed`] on the calling thread pool.
fn train_here(
    cfg: &Config,
    run: &RunDir,
    resume: bool,
    on_step: &mut (dyn FnMut(&StepLog) + Send),
    on_epoch: &mut (dyn FnMut(u64, &CaVae) + Send),
) -> Result<TrainState> {
    let data = load_split(cfg, "train")?;
    std::fs::create_dir_all(&run.root).map_err(|e| Error::io(&run.root, e))?;
    if !resume && checkpoint::exists(&run.latest()) {
        return Err(Error::invalid(
            "--out",
            format!(
                "{} already holds a run; pass --resume to continue it or choose another folder",
                run.root.display()
            ),
        ));
    }
    let resumed_from = if resume && checkpoint::exists(&run.latest()) {
        let s = checkpoint::load_state(&run.latest())?;
        Some((s.epoch, s.batch))
    } else {
        None
    };
    if let Some((done, started)) = resumed_from {
        // Weights from inside an epoch hold part of it: a budget that ends
        // before that epoch would call them trained without saying so.
        if started > 0 && (cfg.train.epochs as u64) <= done {
            return Err(Error::invalid(
                "train.epochs",
                format!(
                    "{} is below {}: the checkpoint in {} has finished {done} epoch(s) and {started} batch(es) of the next",
                    cfg.train.epochs,
                    done + 1,
                    run.latest().display(),
                ),
            ));
        }
        // What was trained must not change: only the epoch budget, the
        // learning rates of epochs not yet run, the thread count (an
        // execution detail: sums may then differ in the last bits), how
        // often checkpoints are written and the controller settings (not
        // used in training) may differ.
        let saved = run.load_config()?;
        // An epoch stopped inside has run some of its batches already.
        let past = |c: &Config| {
            (0..done + u64::from(started > 0))
                .map(|e| c.lr_at(e).to_bits())
                .collect::<Vec<_>>()
        };
        let (mut a, mut b) = (saved.clone(), cfg.clone());
        for c in [&mut a, &mut b] {
            c.train.epochs = 0;
            c.train.lr_steps.clear();
            c.train.lr = 0.0;
            c.train.threads = 0;
            c.train.checkpoint_minutes = None;
            c.train.keep_every = None;
            c.train.device = Default::default();
            c.control = None;
        }
        if a != b || past(&saved) != past(cfg) {
            return Err(Error::invalid(
                "--resume",
                format!(
                    "the config differs from the one saved in {} (only train.epochs, train.threads, train.checkpoint_minutes, train.keep_every, train.device, control and the learning rates of epochs not yet begun may change)",
                    run.config().display()
                ),
            ));
        }
    }
    crate::files::write_atomically(&run.config(), |f| f.write_all(cfg.to_yaml().as_bytes()))?;

    let device = cfg.train.device.training()?;
    let mut model = new_model(cfg, &device)?;
    let mut optim = AdamConfig::new()
        .with_epsilon(cfg.train.adam_epsilon as f32)
        .init();
    let mut state = TrainState::default();
    if resume && checkpoint::exists(&run.latest()) {
        let (m, o, s) = checkpoint::load(&run.latest(), model, Some(optim))?;
        model = m;
        optim = o.expect("optimiser requested");
        state = s;
        truncate_metrics(&run.metrics(), state.step)?;
    } else {
        if let Some(from) = &cfg.train.init_from {
            if !checkpoint::exists(from) {
                return Err(Error::invalid(
                    "train.init_from",
                    format!("{}: no checkpoint here", from.display()),
                ));
            }
            model = checkpoint::load(from, model, None)
                .map_err(|e| Error::invalid("train.init_from", e.to_string()))?
                .0;
        }
        let _ = std::fs::remove_file(run.metrics());
    }
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(run.metrics())
        .map_err(|e| Error::io(run.metrics(), e))?;

    let t = &cfg.train;
    let len = t.t_pred + 1;
    let weights = t.frame_weights();
    // Ids survive the optimiser's steps: one list serves the whole run.
    let trainable = (!t.freeze.is_empty()).then(|| model.trainable_ids(&t.freeze));
    let start = Instant::now();
    let base_elapsed = state.elapsed_s;
    if state.epoch < t.epochs as u64 {
        let here = crate::platform::host::describe();
        if state.machines.last() != Some(&here) {
            state.machines.push(here);
        }
    }
    let every = t
        .checkpoint_minutes
        .map(|m| Duration::from_secs_f64(m * 60.0));
    let mut last_save = Instant::now();
    while state.epoch < t.epochs as u64 {
        let epoch = state.epoch;
        let batches = epoch_batches(&data, len, t.batch, t.homogeneous_controls, t.seed, epoch);
        let lambda = cfg.lambda_at(epoch);
        // A checkpoint from inside this epoch: its batches are the same
        // (the order is a function of seed and epoch), so skip those done.
        let skip = std::mem::take(&mut state.batch) as usize;
        let mut sum = std::mem::take(&mut state.epoch_loss_sum);
        for (bi, windows) in batches.iter().enumerate().skip(skip) {
            let (x, u) = batch_tensors(&data, windows, len, &device);
            let mut rng = step_rng(t.seed, state.step);
            let out = model.forward_weighted(x, u, t.integrator, &mut rng, weights.as_deref());
            let loss =
                out.recon.clone() + out.kl.clone() + out.norm_penalty.clone().mul_scalar(lambda);
            let value = |x: &burn::tensor::Tensor<1>| x.clone().into_scalar::<f32>() as f64;
            let (recon, kl, norm, total) = (
                value(&out.recon),
                value(&out.kl),
                value(&out.norm_penalty),
                value(&loss),
            );
            for (name, v) in [
                ("recon", recon),
                ("kl", kl),
                ("norm_penalty", norm),
                ("loss", total),
            ] {
                if !v.is_finite() {
                    return Err(Error::invalid(
                        "training",
                        format!(
                            "loss term '{name}' is {v} at step {} (epoch {epoch}, batch {bi}); the last good checkpoint is {}",
                            state.step,
                            run.latest().display()
                        ),
                    ));
                }
            }
            let grads = match &trainable {
                Some(ids) => GradientsParams::from_params(&mut loss.backward(), &model, ids),
                None => GradientsParams::from_grads(loss.backward(), &model),
            };
            let lr = cfg.lr_at(epoch);
            model = optim.step(lr, model, grads);
            let entry = StepLog {
                step: state.step,
                epoch,
                batch: bi,
                batches: batches.len(),
                loss: total,
                recon,
                kl,
                norm_penalty: norm,
                lambda,
                lr,
                wall_s: base_elapsed + start.elapsed().as_secs_f64(),
            };
            writeln!(
                log,
                "{}",
                serde_json::to_string(&entry).expect("log serialises")
            )
            .map_err(|e| Error::io(run.metrics(), e))?;
            sum += total;
            state.step += 1;
            // Not after the last batch: the epoch's end saves it next.
            if every.is_some_and(|d| last_save.elapsed() >= d) && bi + 1 < batches.len() {
                log.flush().map_err(|e| Error::io(run.metrics(), e))?;
                let mid = TrainState {
                    batch: bi as u64 + 1,
                    epoch_loss_sum: sum,
                    elapsed_s: base_elapsed + start.elapsed().as_secs_f64(),
                    ..state.clone()
                };
                checkpoint::save(&run.latest(), &model, Some(&optim), &mid)?;
                last_save = Instant::now();
            }
            on_step(&entry);
        }
        let mean = sum / batches.len().max(1) as f64;
        state.epoch += 1;
        state.elapsed_s = base_elapsed + start.elapsed().as_secs_f64();
        if mean < state.best_loss {
            state.best_loss = mean;
            state.best_epoch = Some(epoch);
            checkpoint::save(&run.best(), &model, None, &state)?;
        }
        log.flush().map_err(|e| Error::io(run.metrics(), e))?;
        checkpoint::save(&run.latest(), &model, Some(&optim), &state)?;
        if t.keep_every.is_some_and(|k| state.epoch % k == 0) {
            checkpoint::save(&run.kept(state.epoch), &model, None, &state)?;
        }
        last_save = Instant::now();
        on_epoch(state.epoch, &model);
    }
    Ok(state)
}

/// Drops log lines of steps a resumed run will redo.
fn truncate_metrics(path: &Path, keep_steps: u64) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .filter(|l| serde_json::from_str::<StepLog>(l).is_ok_and(|s| s.step < keep_steps))
        .map(|l| format!("{l}\n"))
        .collect();
    crate::files::write_atomically(path, |f| f.write_all(kept.as_bytes()))
}

/// Training seconds whose pace [`time_left`] takes: about a dozen steps of
/// a cartpole PAIG run and thousands of a caVAE's, so a resume on a faster
/// or slower machine shows within minutes.
const PACE_S: f64 = 600.0;

/// Seconds of training a run needs to reach `epochs` at the pace of its
/// last [`PACE_S`] of logged training (at least its last step; None with
/// fewer than two steps logged, or when the log already reaches `epochs`).
/// Epochs are taken to have as many batches as the last logged one.
pub fn time_left(run: &RunDir, epochs: usize) -> Option<f64> {
    let text = std::fs::read_to_string(run.metrics()).ok()?;
    let logs: Vec<StepLog> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let (last, before) = logs.split_last()?;
    let first = before
        .iter()
        .find(|s| last.wall_s - s.wall_s <= PACE_S)
        .or(before.last())?;
    let (steps, wall) = (
        last.step.checked_sub(first.step)?,
        last.wall_s - first.wall_s,
    );
    let total = (epochs * last.batches) as u64;
    let left = total.checked_sub(last.step + 1).filter(|&n| n > 0)?;
    (steps > 0 && wall >= 0.0).then(|| wall / steps as f64 * left as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_left_is_the_recent_pace_times_the_steps_to_go() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::new(dir.path());
        assert_eq!(time_left(&run, 3), None, "no log");
        let line = |step: u64, wall_s: f64| {
            let s = StepLog {
                step,
                epoch: step / 10,
                batch: (step % 10) as usize,
                batches: 10,
                loss: 1.0,
                recon: 1.0,
                kl: 0.0,
                norm_penalty: 0.0,
                lambda: 0.0,
                lr: 1e-3,
                wall_s,
            };
            serde_json::to_string(&s).unwrap() + "\n"
        };
        // 60 steps of 1000 s, then 50 of 2 s: only the last 600 s count.
        let log: String = (0..60)
            .map(|i| line(i, 1000.0 * i as f64))
            .chain((60..110).map(|i| line(i, 59000.0 + 2.0 * (i - 59) as f64)))
            .collect();
        std::fs::write(run.metrics(), &log).unwrap();
        // Step 109 done; 20 epochs of 10 batches end at step 199: 90 to go.
        assert_eq!(time_left(&run, 20), Some(180.0));
        assert_eq!(time_left(&run, 11), None, "done");
        // Steps slower than the window: the last one sets the pace.
        let slow: String = (0..60).map(|i| line(i, 1000.0 * i as f64)).collect();
        std::fs::write(run.metrics(), slow).unwrap();
        assert_eq!(time_left(&run, 7), Some(10_000.0));
        std::fs::write(run.metrics(), line(0, 1.0)).unwrap();
        assert_eq!(time_left(&run, 20), None, "one step gives no pace");
    }
}
