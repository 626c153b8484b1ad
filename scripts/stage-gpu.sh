#!/usr/bin/env bash
# Builds the release binary and the test binaries here (the device machine
# has no Rust toolchain) and packs them into .gpu/, which
# .git/info/exclude ignores and the device tool's `carry` takes along (G
# names another folder, to keep two builds side by side).
set -euo pipefail
cd "$(dirname "$0")/.."
G="${G:-.gpu}"
cargo build --release -q
mkdir -p "$G"
cp target/release/blaze "$G/blaze"
for t in validate physics agreement ptx polyhedra mesh failure_modes dynamic restart history patch frame onset; do
  exe=$(cargo test --release --no-run --test "$t" --message-format=json 2>/dev/null | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and "test" in m["target"]["kind"]:
        print(m["executable"])' | tail -n 1)
  cp "$exe" "$G/test-$t"
done
# Stripped and xz-packed (the embedded PTX is most of each binary, and
# packs tenfold): all of them fit the device tool's carry with room to
# spare. scripts/gpu-check.sh unpacks them there.
for f in "$G"/blaze "$G"/test-*; do
  case "$f" in *.xz) continue ;; esac
  strip --strip-all "$f" && xz -T0 -f "$f"
done
ls -la "$G"
