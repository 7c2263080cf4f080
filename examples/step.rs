use burn::optim::{AdamConfig, GradientsParams};
use lagvae::config::Config;
use lagvae::data::windows::{batch_tensors, epoch_batches};
use lagvae::train::{load_split, new_model, step_rng, training_device};
use std::time::Instant;
fn main() {
    let cfg = Config::load(
        std::path::Path::new("configs/pendulum/cavae.yaml"),
        &["data=/tmp/d/pendulum".into()],
    )
    .unwrap();
    let data = load_split(&cfg, "train").unwrap();
    let device = training_device();
    let mut model = new_model(&cfg, &device).unwrap();
    let mut optim = AdamConfig::new().init();
    let batches = epoch_batches(&data, 5, 512, true, 0, 0);
    println!("{} batches", batches.len());
    for (i, w) in batches.iter().take(8).enumerate() {
        let t0 = Instant::now();
        let (x, u) = batch_tensors(&data, w, 5, &device);
        let t1 = t0.elapsed();
        let mut rng = step_rng(0, i as u64);
        let out = model.forward(x, u, cfg.train.integrator, &mut rng);
        let loss = out.recon.clone() + out.kl.clone() + out.norm_penalty.clone().mul_scalar(0.01);
        let l = loss.clone().into_scalar::<f32>();
        let t2 = t0.elapsed();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
        println!("step {i}: loss {l:.2} recon {:.2} kl {:.3}  batch {:.0} ms fwd {:.0} ms total {:.0} ms", out.recon.into_scalar::<f32>(), out.kl.into_scalar::<f32>(), t1.as_secs_f64()*1e3, (t2-t1).as_secs_f64()*1e3, t0.elapsed().as_secs_f64()*1e3);
    }
}
