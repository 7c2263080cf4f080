# The example double pendulum in shaded frames
# (systems/double_pendulum_shaded). This base, the caVAE, is refused there:
# its encoder reads and its decoder draws one object per channel on black.
# A model whose encoder and decoder are whole-image MLPs trains: the
# plain_vae variant (in a sweep: variants: [plain_vae]), or
#   lagvae train configs/double_pendulum_shaded/cavae.yaml --out runs/dps --set model.encoder=mlp --set model.decoder=mlp
# Data: lagvae generate --system double_pendulum_shaded --out data/double_pendulum_shaded
extends: ../double_pendulum/cavae.yaml
system: double_pendulum_shaded
data: data/double_pendulum_shaded
