# Lagrangian caVAE on the fully actuated cartpole (docs/paper.md).
# Data: lagvae generate --system cartpole --out data/cartpole
# Cart: Gaussian position r from the red channel; pole: von Mises angle phi
# from the green channel read through an attention window centred on the cart.
system: cartpole
data: data/cartpole
model:
  latent: stochastic      # stochastic (caVAE) | deterministic (caAE)
  encoder_hidden: 300     # per object: MLP 4096 -> 300 -> 300 -> code, ELU
  content_hidden: 100     # per object: content MLP 1 -> 100 -> 100 -> 4096, ELU
  dynamics_hidden:        # tanh MLPs on (r, cos phi, sin phi)
    mass: 300
    potential: 100
    input: 100
  pivot: content_centre   # the pole hangs from the centre of the cart as drawn (frame_origin: (r, 0))
  position_mean: linear   # r = the encoder's output (tanh, the paper's, saturated at +-1 for half the track and stayed there; see results/two_dof_progress.md)
train:
  t_pred: 4               # windows of 5 frames
  integrator: euler       # Euler while training, as the paper
  lr: 1.0e-3
  lr_steps: [[30, 3.0e-4], [51, 1.0e-4]]  # [epoch, lr]: lr from that epoch on (the training recon stopped falling at 1e-3 from epoch 23, 97-105, and at 3e-4 from epoch 44, 90-91)
  adam_epsilon: 1.0e-8    # PyTorch's default
  batch: 1024
  epochs: 500
  lambda: 0.01            # weight of (mean ||(alpha, beta)|| - 1)^2
  lambda_anneal: false    # true: lambda = min(epoch / 8000, 0.375)
  homogeneous_controls: true
  seed: 0
  threads: 0              # 0: all cores
eval:
  integrator: rk4
control:                  # energy-based swing-up (docs/paper.md)
  start: [0.9, 3.14, 0.0, 0.0]  # [r, phi, rdot, phidot]: pole hanging down
  goal: [0.0, 0.0]              # centred, upright
  kp: [5.0, 29.0]
  kd: [1.0, 9.0]
  steps: 100                    # of 0.05 s
