# The cartpole model: the one README's numbers come from and `lagvae
# reproduce` reuses. Trained with the corrected starting velocity
# (model.start_velocity: corrected) and the flat track (model.ignorable:
# [r]): one epoch of the paper's 5-frame windows from
# pretrained/cartpole-plain-start, which was this folder's model before
# (results/horizon.md, "The starting velocity"). Test MSE 3.493e-3 (the
# paper's 3.593e-3); VPT median 20 steps over all rollouts, 37 on those
# whose cart stays in view (the pendulum model: 27.5), 55.5 under zero
# control; its input response oriented like the truth (alignment +0.544);
# control 98 % on the seed-0 starts its auto setting below was chosen on,
# 96 % on the held-out seed 1.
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
  ignorable:
  - r
  hgn_latent: 4
  start_velocity: corrected
train:
  t_pred: 4
  integrator: rk4
  lr: 0.0001
  lr_steps: []
  adam_epsilon: 1e-8
  batch: 1024
  epochs: 1
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 1
  init_from: pretrained/cartpole-plain-start/checkpoints/best
  checkpoint_minutes: 10.0
  keep_every: 1
  late_frames: null
  freeze: []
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
  auto:                 # --gains auto for this model, chosen on the seed-0 starts (results/horizon.md)
    omega: 6.0
    zeta: 1.0
    filter:
      alpha: 0.6
      beta: 0.3
      predict: learned
    note: 'chosen by `lagvae tune pretrained/cartpole`: 24 settings on 50 starts of seed 0, 100 steps; 98 % there (1 setting(s) at that rate, neighbours 77 %); 96 % on the 50 held-out starts of seed 1'
