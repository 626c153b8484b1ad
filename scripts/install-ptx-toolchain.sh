#!/usr/bin/env bash
# Installs the toolchain that compiles blaze's kernels to PTX on Debian:
# rustc 1.96 with the nvptx64 target and library sources (rustc-web,
# rust-web-src), LLVM 22 (llvm-link, opt, llc), and llvm-bitcode-linker
# built from the shipped sources. Prints the PATH entries to add.
# Idempotent: a second run installs nothing and rebuilds nothing.
set -euo pipefail

LINKER_DIR="${BLAZE_LINKER_DIR:-/opt/blaze-ptx}"
if ! [ -x /usr/bin/rustc ] || ! [ -d /usr/lib/rustlib/src/rust/library ] || ! [ -x /usr/lib/llvm-22/bin/llc ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q rustc-web cargo-web rust-web-src llvm-22
fi
if ! [ -x "$LINKER_DIR/release/llvm-bitcode-linker" ]; then
  src=/usr/lib/rustlib/src/rust/src/tools/llvm-bitcode-linker
  (cd "$src" && CARGO_TARGET_DIR="$LINKER_DIR" cargo build --release -q)
fi
echo "$LINKER_DIR/release:/usr/lib/llvm-22/bin"
