# The cartpole in anti-aliased frames (systems/cartpole_antialiased): the
# recipe of pretrained/cartpole (one epoch from
# pretrained/cartpole-plain-start with the flat track and the corrected
# starting velocity) on frames whose pixels are the share each object
# covers. `lagvae train configs/cartpole_antialiased/cavae.yaml --set
# train.threads=1 --set train.seed=0` gives these weights byte for byte.
# Test MSE 0.769e-3 on its own frames (not comparable with the paper's
# hard-edged ones); r within 0.005 m, phi within 0.006 rad; VPT median 25,
# 49 in view, 60 under zero control; control with the one default auto
# setting (5, 0.7), no filter: 98 % of the held-out seed-1 starts
# (results/control.md).
system: cartpole_antialiased
data: data/cartpole_antialiased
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
  keep_every: null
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
