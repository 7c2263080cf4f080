# Lagrangian caVAE on the pendulum (docs/paper.md).
# Data: lagvae generate --system pendulum --out data/pendulum
system: pendulum
data: data/pendulum
model:
  latent: stochastic      # stochastic (caVAE) | deterministic (caAE)
  encoder_hidden: 300     # MLP 1024 -> 300 -> 300 -> (alpha, beta, kappa), ELU
  content_hidden: 100     # content MLP 1 -> 100 -> 100 -> 1024, ELU
  dynamics_hidden:        # tanh MLPs on (cos phi, sin phi)
    mass: 50
    potential: 50
    input: 50
train:
  t_pred: 4               # windows of 5 frames
  integrator: euler       # Euler while training, as the paper
  lr: 1.0e-3
  lr_steps: [[120, 3.0e-4], [200, 1.0e-4]]  # [epoch, lr]: lr from that epoch on (the paper: constant)
  adam_epsilon: 1.0e-8    # PyTorch's default
  batch: 512
  epochs: 300
  lambda: 0.01            # weight of (mean ||(alpha, beta)|| - 1)^2
  lambda_anneal: false    # true: lambda = min(epoch / 8000, 0.375)
  homogeneous_controls: true
  seed: 0
  threads: 0              # 0: all cores
eval:
  integrator: rk4
control:                  # energy-based swing-up (docs/paper.md)
  start: [3.14, 0.0]      # [phi, phidot]: hanging down
  goal: [0.0]             # upright
  kp: [6.0]
  kd: [1.0]
  steps: 100              # of 0.05 s
