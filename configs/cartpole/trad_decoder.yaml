# Ablation: caEncoder + tradDecoder: coordinate-aware encoders; a plain MLP
# decoder from the latent embedding to the whole image. Everything else as
# cavae.yaml.
extends: cavae.yaml
model:
  decoder: mlp
  pivot: frame_origin     # no content images to take the pivot from
