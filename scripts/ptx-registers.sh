#!/usr/bin/env bash
# Registers and spills of each entry of the committed PTX, by NVIDIA's
# ptxas, on a machine without a GPU or CUDA: ptxas comes from the
# nvidia-cuda-nvcc-cu12 wheel (about 40 MB, fetched once into $CACHE).
# The launch bounds the host writes at load (Kernel::min_blocks) are not
# in the committed PTX, so bounded kernels show their unbounded count.
#   usage: scripts/ptx-registers.sh [FILE.ptx] [ARCH]   (default: sm_90)
set -euo pipefail
cd "$(dirname "$0")/.."
ptx="${1:-kernels/ptx/blaze_kernels.sm_90.ptx}"
arch="${2:-sm_90}"
CACHE="${CACHE:-$HOME/.cache/blaze-ptxas}"
P="$CACHE/nvidia/cuda_nvcc/bin/ptxas"
if [ ! -x "$P" ]; then
  mkdir -p "$CACHE"
  python3 -m pip download -q --no-deps --only-binary=:all: --platform manylinux2014_x86_64 \
    --python-version 3.12 nvidia-cuda-nvcc-cu12==12.8.93 -d "$CACHE"
  (cd "$CACHE" && unzip -q -o nvidia_cuda_nvcc_cu12-*.whl 'nvidia/cuda_nvcc/bin/ptxas')
  chmod +x "$P"
fi
"$P" -arch="$arch" -v "$ptx" -o /dev/null 2>&1 |
  awk '/Compiling entry/ {e = $(NF - 2)} /spill stores/ {sp = $5 " B spilled"} /Used/ {print e, $5, "registers,", sp}' |
  tr -d "'" | sort
