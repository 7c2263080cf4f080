# Ablation: Lagrangian + coordinate-aware autoencoder (deterministic latents,
# no KL), paper-facts section 4. Everything else as cavae.yaml.
extends: cavae.yaml
model:
  variant: caae
