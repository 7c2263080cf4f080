# Ablation: caEncoder + tradDecoder: coordinate-aware encoders; a plain MLP
# decoder from the latent embedding to the whole image. Everything else as
# cavae.yaml.
extends: cavae.yaml
model:
  decoder: mlp
  elbow: learned_point    # no content images to take the elbow from
