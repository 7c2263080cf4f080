# The cartpole model of the README until 2026-12-24, when the model trained
# from it with the corrected starting velocity took its place as
# pretrained/cartpole (results/horizon.md); the paper's plain two-frame
# difference starts its rollouts. Test MSE 3.569e-3 (the paper's 3.593e-3),
# its input response oriented like the truth, 94 % swing-ups with --gains auto
# on held-out starts (results/control.md). Made from pretrained/cartpole-epoch27
# in two RK4 epochs with one constant input matrix read at q = 0
# (results/cartpole_input_matrix.md); the checkpoint is that run's epoch 2,
# chosen on the seed-0 control starts among its 8 kept epochs.
system: cartpole
data: data/cartpole
model:
  latent: stochastic
  encoder_hidden: 300
  content_hidden: 100
  dynamics_hidden:
    mass: 300
    potential: 100
    input: 100
  encoder: coordinate_aware
  decoder: coordinate_aware
  dynamics: lagrangian
  elbow: learned_point
  pivot: content_centre
  position_mean: linear
  unet:
  - 8
  - 16
  - 32
  paig_mask: blob
  conv: fused
  paig_head: sparse
  input_matrix: constant
  hgn_latent: 4
train:
  t_pred: 4
  integrator: rk4
  lr: 0.0001
  lr_steps: []
  adam_epsilon: 1e-8
  batch: 1024
  epochs: 2
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 1
  init_from: pretrained/cartpole-epoch27/checkpoints/best
  checkpoint_minutes: 10.0
  device: cpu
eval:
  integrator: rk4
  horizon:
    steps: 60
    trajectories: 32
control:
  start:
  - 0.9
  - 3.14
  - 0.0
  - 0.0
  goal:
  - 0.0
  - 0.0
  kp:
  - 5.0
  - 29.0
  kd:
  - 1.0
  - 9.0
  steps: 100
  auto:                 # --gains auto for this model, chosen on the seed-0 starts (results/control.md)
    omega: 6.0
    zeta: 1.0
    filter:
      alpha: 0.3
      beta: 0.1
      predict: learned
    note: "chosen with lagvae control RUN --checkpoint epoch-N --starts 50 --seed 0 --steps 100 --gains auto --omega W --zeta Z [--filter A,B --filter-predict learned] over the 8 kept epochs of the fine-tune, (W, Z) in {(5, 0.7), (6, 1)} with the filter (0.3, 0.1); without the filter this model reaches 10 % (seed 0); reported on seed 1"
