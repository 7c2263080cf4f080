# The acrobot model: one epoch fine-tuned from pretrained/acrobot-euler
# with RK4 rollouts and the corrected starting velocity
# (model.start_velocity: corrected), lr 1e-4, a constant lambda of 0.01
# (results/horizon.md, "The starting velocity"). Test MSE 1.950e-3 (the
# paper's 2.741e-3), median VPT 16 steps; control with --gains auto and
# the one default setting (5, 0.7): 100 % of the held-out seed-1 starts
# (results/control.md). Its control.tuned gains belonged to the Euler
# model and are not carried over.
system: acrobot
data: data/acrobot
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
  elbow: content_end
  pivot: frame_origin
  position_mean: tanh
  unet:
  - 8
  - 16
  - 32
  paig_mask: blob
  conv: fused
  paig_head: sparse
  input_matrix: learned
  ignorable: []
  hgn_latent: 4
  start_velocity: corrected
train:
  t_pred: 4
  integrator: rk4
  lr: 0.0001
  lr_steps: []
  adam_epsilon: 1e-8
  batch: 256
  epochs: 1
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 1
  init_from: pretrained/acrobot-euler/checkpoints/best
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
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  goal:
  - 3.14
  - 0.0
  kp:
  - 35.0
  - 20.0
  kd:
  - 25.0
  - 1.05
  steps: 100
