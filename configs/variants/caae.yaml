# Ablation "Lagrangian + caAE": the coordinate-aware autoencoder, with
# deterministic latents (the encoders' means) and no KL term.
# Composed onto a system's base config: configs/<system>/cavae.yaml.
model:
  latent: deterministic
