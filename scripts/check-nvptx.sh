#!/usr/bin/env bash
# Builds the kernels crate for nvptx64-nvidia-cuda (no std, no alloc), so a
# change that would not compile for the GPU fails CI on a machine without one.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
extra_path=$("$here/install-ptx-toolchain.sh" | tail -n 1)
cd "$here/../kernels"
export PATH="$extra_path:$PATH"
RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 RUSTFLAGS="-C target-cpu=sm_70 -D warnings" \
  /usr/bin/cargo build --release --target nvptx64-nvidia-cuda -Zbuild-std=core \
  --target-dir "${BLAZE_PTX_TARGET_DIR:-../target/nvptx-check}" -q
echo "kernels build for nvptx64-nvidia-cuda: ok"
