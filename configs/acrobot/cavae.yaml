# Lagrangian caVAE on the fully actuated acrobot (docs/paper.md).
# Data: lagvae generate --system acrobot --out data/acrobot
# Link 1: von Mises angle from the red channel; link 2: von Mises absolute
# angle from the green channel read through an attention window centred on
# the end of link 1: twice the centroid of link 1's content image, the far
# end of a rod hinged at the pivot (elbow: content_end). The paper's
# l1 (sin phi1, cos phi1), a learned length along a fixed direction, and a
# freely learned point (elbow: learned_point) both leave the elbow free to
# drift from the link it belongs to; see results/two_dof_progress.md.
system: acrobot
data: data/acrobot
model:
  latent: stochastic      # stochastic (caVAE) | deterministic (caAE)
  encoder_hidden: 300     # per object: MLP 4096 -> 300 -> 300 -> code, ELU
  content_hidden: 100     # per object: content MLP 1 -> 100 -> 100 -> 4096, ELU
  dynamics_hidden:        # tanh MLPs on (cos phi1, sin phi1, cos psi2, sin psi2)
    mass: 300
    potential: 100
    input: 100
  elbow: content_end      # content_end | learned_point
train:
  t_pred: 4               # windows of 5 frames
  integrator: euler       # Euler while training, as the paper
  lr: 1.0e-3
  lr_steps: [[27, 3.0e-4]]  # [epoch, lr]: lr from that epoch on (training recon fell only 63 -> 56 over epochs 13-25 at 1e-3)
  adam_epsilon: 1.0e-8    # PyTorch's default
  batch: 256
  epochs: 1000            # the paper: about 1000
  lambda: 0.01            # used when lambda_anneal is false
  lambda_anneal: true     # lambda = min(epoch / 8000, 0.375), as the paper's acrobot
  homogeneous_controls: true
  seed: 0
  threads: 0              # 0: all cores
eval:
  integrator: rk4
control:                  # energy-based swing-up (docs/paper.md)
  start: [0.0, 0.0, 0.0, 0.0]   # [phi1, phi2, phi1dot, phi2dot]: hanging down
  goal: [3.14, 0.0]             # upright
  kp: [35.0, 20.0]
  kd: [25.0, 1.05]
  steps: 100                    # of 0.05 s
