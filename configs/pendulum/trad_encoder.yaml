# Ablation: tradEncoder + caDecoder: one plain MLP encoder over the whole image
# (all channels, no attention window) gives every coordinate; the decoder
# stays coordinate-aware. Everything else as cavae.yaml.
extends: cavae.yaml
model:
  encoder: mlp
