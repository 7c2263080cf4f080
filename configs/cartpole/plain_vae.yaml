# Baseline: Lagrangian + plain VAE: plain MLP encoder and decoder over the
# whole image, Lagrangian latent dynamics. Everything else as cavae.yaml.
extends: cavae.yaml
model:
  encoder: mlp
  decoder: mlp
