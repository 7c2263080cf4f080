# Baseline "MLP dynamics + caVAE": qddot = MLP(e(q), qdot, u) (tanh, hidden
# width model.dynamics_hidden.mass) in place of the Lagrangian.
# Composed onto a system's base config: configs/<system>/cavae.yaml.
model:
  dynamics: mlp
