#!/usr/bin/env bash
# Installs the system packages olx needs on Debian 12 (run as root):
#   MuJoCo 2.2.2 and its sample models, libclang for bindgen, Mesa EGL and OSMesa for
#   offscreen rendering, SLURM's daemons and client for job-array sweeps, and X11 for the
#   teleop window (Xvfb and xdotool to test it) and udev for its gamepads. Idempotent:
#   packages already present are left alone.
set -euo pipefail

packages=(
  libmujoco-dev        # MuJoCo 2.2.2 headers and library
  libmujoco-samples    # MuJoCo's sample models (used by tests and benchmarks)
  libclang-dev         # bindgen needs libclang
  gcc                  # the error shim and vendored compression codecs are C
  libegl1 libegl-mesa0 libgl1-mesa-dri   # EGL surfaceless rendering on Mesa (CPU)
  libosmesa6           # OSMesa fallback renderer
  munge slurmctld slurmd slurm-client   # a one-node SLURM for `olx sweep --slurm` (scripts/slurm_local.sh)
  libx11-6 libxcursor1 # the `olx teleop` window (X11)
  xvfb xdotool         # a virtual display and key presses for the teleop test
  libudev-dev pkg-config   # gamepads for `olx teleop` (gilrs reads them through udev)
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup.sh: missing packages: ${missing[*]}; run as root (or: sudo apt-get install ${missing[*]})" >&2
    exit 1
  fi
  echo "setup.sh: installing ${missing[*]}"
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup.sh: cargo not found. olx needs Rust >= 1.85 (Debian 12's rustc is too old);" >&2
  echo "install it with rustup (https://rustup.rs) and run this script again." >&2
  exit 1
fi
echo "setup.sh: system packages ready ($(cargo --version))"
