# Ablation "tradEncoder + caDecoder": one plain MLP encoder over the whole
# image (all channels, no attention window) gives every coordinate; the
# decoder stays coordinate-aware.
# Composed onto a system's base config: configs/<system>/cavae.yaml.
model:
  encoder: mlp
