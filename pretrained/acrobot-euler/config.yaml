# The acrobot model before 2026-12-24 (pretrained/acrobot until then):
# trained with Euler rollouts (results/acrobot.md), test MSE 2.454e-3.
# Results written before that day that name pretrained/acrobot mean this
# model. pretrained/acrobot is one epoch fine-tuned from it.
system: acrobot
data: data/acrobot
model:
  variant: cavae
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
  unet:
  - 8
  - 16
  - 32
train:
  t_pred: 4
  integrator: euler
  lr: 0.001
  lr_steps:
  - - 27
    - 0.0003
  adam_epsilon: 1e-8
  batch: 256
  epochs: 1000
  lambda: 0.01
  lambda_anneal: true
  homogeneous_controls: true
  seed: 0
  threads: 1
eval:
  integrator: rk4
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
  tuned:                    # lagvae control pretrained/acrobot-euler --gains tuned
    kp: [70.0, 80.0]
    kd: [35.0, 20.0]
    note: "chosen on the 50 seed-0 starts at 200 steps from a grid (Kp1 35/70/140, Kp2 20/40/80/160, Kd1 25/35/50/100, Kd2 1.05/5/10/20); the paper's gains (link 2: Kp 20, Kd 1.05) leave link 2 swinging (0 % of 50 starts at 100 and 200 steps). Held-out starts (seed 1): 84 % at 100 steps, 100 % at 200. See results/control.md."
