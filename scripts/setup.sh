#!/usr/bin/env bash
# One-time (idempotent) set-up of a fresh machine for lagvae:
#   1. Debian packages for off-screen EGL rendering (Mesa), the build, and a
#      single-node Slurm for the Slurm executor's tests (scripts/slurm-local.sh),
#   2. MuJoCo 3.17.0 shared library + headers from the PyPI wheel into third_party/,
#   3. the release build of the `lagvae` binary.
# Re-running it skips whatever is already in place.
#
#   scripts/setup.sh          the CPU build
#   scripts/setup.sh --gpu    the build with the `gpu` feature (burn's wgpu
#                             backend; `--device gpu`), as CI runs it: its
#                             tests run on Mesa's lavapipe where there is no GPU
set -euo pipefail

features=()
case "${1:-}" in
  "") ;;
  --gpu) features=(--features gpu) ;;
  *) echo "scripts/setup.sh: unknown argument '$1' (expected nothing or --gpu)" >&2; exit 2 ;;
esac

MUJOCO_VERSION=3.17.0
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="$root/third_party/mujoco"

say() { printf '[setup] %s\n' "$*"; }

# --- 1. system packages ------------------------------------------------------
# mesa-vulkan-drivers + libvulkan1: lavapipe (Vulkan on the CPU), for the
# GPU build's tests on a machine without a GPU.
pkgs=(libegl1 libegl-mesa0 libgl1-mesa-dri ca-certificates fonts-dejavu-core
      slurmctld slurmd slurm-client munge mesa-vulkan-drivers libvulkan1)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# pip fetches the MuJoCo wheel; any python3 with pip will do (Debian's or pyenv's).
if ! command -v python3 >/dev/null 2>&1; then
  missing+=(python3 python3-pip)
elif ! python3 -m pip --version >/dev/null 2>&1; then
  missing+=(python3-pip)
fi
if ((${#missing[@]})); then
  say "installing Debian packages: ${missing[*]}"
  sudo_cmd=""
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd="sudo"; fi
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  say "Debian packages present"
fi

# --- 2. MuJoCo from the PyPI wheel --------------------------------------------
if [ -f "$dest/lib/libmujoco.so.$MUJOCO_VERSION" ] && [ -L "$dest/lib/libmujoco.so" ] \
   && [ -f "$dest/include/mujoco/mujoco.h" ]; then
  say "MuJoCo $MUJOCO_VERSION present in third_party/mujoco"
else
  say "fetching MuJoCo $MUJOCO_VERSION from PyPI"
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  python3 -m pip download --quiet --no-deps --only-binary=:all: "mujoco==$MUJOCO_VERSION" -d "$tmp"
  wheel="$(ls "$tmp"/mujoco-*.whl | head -n1)"
  python3 -m zipfile -e "$wheel" "$tmp/x"
  stage="$dest.partial"
  rm -rf "$stage"
  mkdir -p "$stage/lib" "$stage/include"
  cp "$tmp/x/mujoco/libmujoco.so.$MUJOCO_VERSION" "$stage/lib/"
  ln -s "libmujoco.so.$MUJOCO_VERSION" "$stage/lib/libmujoco.so"
  cp -r "$tmp/x/mujoco/include/mujoco" "$stage/include/"
  rm -rf "$dest"
  mv "$stage" "$dest"   # appears whole or not at all
  say "MuJoCo installed in $dest"
fi

# --- 3. build ------------------------------------------------------------------
if ! command -v cargo >/dev/null 2>&1; then
  echo "[setup] cargo not found: install Rust (https://rustup.rs) and re-run" >&2
  exit 1
fi
say "building the release binary ${features[*]}"
cd "$root"
cargo build --release --locked "${features[@]}"
say "done: $root/target/release/lagvae"
