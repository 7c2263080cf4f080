# Baseline "Lagrangian + plain VAE": plain MLP encoder and decoder over the
# whole image, Lagrangian latent dynamics.
# Composed onto a system's base config: configs/<system>/cavae.yaml.
model:
  encoder: mlp
  decoder: mlp
