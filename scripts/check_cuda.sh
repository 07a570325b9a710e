#!/usr/bin/env bash
# Optional check (not part of CI): compiles the `cuda` feature (candle's CUDA backend) on a
# machine with no CUDA toolkit and no GPU. It runs `cargo check` and `cargo clippy -D warnings`
# on the whole workspace with `--features cuda`, all targets; it builds no binary and runs
# nothing on a GPU, so it shows that the CUDA code paths compile, not that they work.
#
# The toolkit comes from NVIDIA's PyPI wheels, pinned below, installed into a virtual
# environment ($OLX_CUDA_ENV, default ~/.cache/olx/cudaenv; reused when the pins are already
# there). The CUDA 12 wheels ship no nvcc (only ptxas and libnvvm), so this uses CUDA 13.4, the
# newest toolkit cudarc 0.19.10 knows; its wheels lay out a whole toolkit root under
# site-packages/nvidia/cu13 (bin/nvcc and nvcc.profile, include/, lib/, nvvm/).
#
# candle-kernels' build script (cudaforge) compiles its kernels with nvcc (PTX, and a static
# library of the MoE/GGUF kernels, which needs g++ as nvcc's host compiler). It finds nvcc on
# PATH and, with no nvidia-smi, takes the GPU generation from CUDA_COMPUTE_CAP (default 90,
# an H100: sm_90a); cudarc's build script reads the CUDA version from `nvcc --version`.
# The first run takes about 25 minutes on 2 busy cores, nearly all of it nvcc; later runs are
# incremental. The build goes to $CARGO_TARGET_DIR, by default a target directory of its own
# (~/.cache/olx/target-cuda) beside CI's (~/.cache/olx/target), which is left alone.
set -euo pipefail
cd "$(dirname "$0")/.."

venv="${OLX_CUDA_ENV:-$HOME/.cache/olx/cudaenv}"
wheels=(
  nvidia-cuda-nvcc==13.4.92    # nvcc, ptxas, nvlink, fatbinary, cudafe++
  nvidia-nvvm==13.4.92         # cicc and libdevice
  nvidia-cuda-crt==13.4.92     # nvcc's include/crt headers
  nvidia-cuda-runtime==13.4.92 # cuda_runtime.h, cuda.h, cuda_fp16.h, ...
  nvidia-cuda-cccl==13.3.5.0.6 # cub, thrust, libcu++ (its own numbering; the newest for 13.x)
)

bash scripts/setup.sh
if ! command -v g++ >/dev/null 2>&1; then
  echo "check_cuda.sh: nvcc needs g++ as its host compiler: apt-get install g++" >&2
  exit 1
fi

if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
installed="$("$venv/bin/python" -m pip freeze 2>/dev/null || true)"
missing=()
for w in "${wheels[@]}"; do
  grep -qixF "$w" <<<"$installed" || missing+=("$w")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "check_cuda.sh: installing ${missing[*]} into $venv"
  "$venv/bin/python" -m pip install -q "${wheels[@]}"
fi

site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
export CUDA_ROOT="$site/nvidia/cu13"
export CUDA_HOME="$CUDA_ROOT" CUDA_PATH="$CUDA_ROOT"
export PATH="$CUDA_ROOT/bin:$PATH"
export CUDA_COMPUTE_CAP="${CUDA_COMPUTE_CAP:-90}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/olx/target-cuda}"
nvcc --version | grep release

cargo check --workspace --all-targets --features cuda
cargo clippy --workspace --all-targets --features cuda -- -D warnings
echo "check_cuda.sh: the cuda feature compiles (nothing was run on a GPU)"
