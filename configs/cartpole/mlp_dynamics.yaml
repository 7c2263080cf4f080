# Baseline: MLP dynamics + caVAE: qddot = MLP(e(q), qdot, u) (tanh, hidden
# model.dynamics_hidden.mass) instead of the Lagrangian. Everything else as
# cavae.yaml.
extends: cavae.yaml
model:
  dynamics: mlp
