#!/usr/bin/env bash
# Runs on the GPU machine, from the repository root, with the binaries of
# scripts/stage-gpu.sh in .gpu/: GPU tests, validate, compute-sanitizer,
# then the benchmarks; prints a short table last. Logs go to $OUT.
#   usage: scripts/gpu-check.sh [quick|full]
set -uo pipefail
mode="${1:-full}"
OUT="${OUT:-/tmp/blaze-gpu}"
mkdir -p "$OUT"
G=.gpu
declare -a rows
run() { # name, command...
  local name="$1"; shift
  local t0=$(date +%s%N)
  "$@" >"$OUT/$name.log" 2>&1
  local rc=$?
  local ms=$(( ($(date +%s%N) - t0) / 1000000 ))
  rows+=("$(printf '%-28s %-5s %6d.%03d s' "$name" "$([ $rc = 0 ] && echo ok || echo FAIL)" $((ms / 1000)) $((ms % 1000)))")
  echo "== $name: rc=$rc"; tail -n 25 "$OUT/$name.log"
}
nvidia-smi -L
run info $G/blaze info
run test-ptx $G/test-ptx
run test-validate-gpu $G/test-validate --ignored --test-threads=1
run test-physics-gpu $G/test-physics --ignored --test-threads=1
run test-agreement $G/test-agreement --ignored --test-threads=1 --nocapture
run test-polyhedra-gpu $G/test-polyhedra --ignored --test-threads=1
run validate-gpu $G/blaze validate --device gpu
if [ "$mode" = full ]; then
  run memcheck compute-sanitizer --tool memcheck --error-exitcode 1 $G/blaze run scenes/sanitizer.toml --out "$OUT/san1" --device gpu --quiet
  run racecheck compute-sanitizer --tool racecheck --error-exitcode 1 $G/blaze run scenes/sanitizer.toml --out "$OUT/san2" --device gpu --quiet
  run bench $G/blaze bench --device gpu --n 10000,100000,1000000,10000000 --warmup 10 --json "$OUT/bench.json"
  run ablations $G/blaze bench --device gpu --n 100000,1000000 --warmup 10 --ablations --json "$OUT/ablations.json"
  run bench-polyhedra $G/blaze bench --device gpu --shape polyhedron --n 10000,100000,1000000 --warmup 200 --steps 200 --json "$OUT/bench-poly.json"
  run packing-gpu $G/blaze run scenes/packing.toml --out "$OUT/packing" --device gpu --quiet
else
  run bench $G/blaze bench --device gpu --n 10000,1000000 --warmup 5
fi
echo
echo "== summary"
printf '%s\n' "${rows[@]}"
[ -f "$OUT/bench.log" ] && cat "$OUT/bench.log"
[ -f "$OUT/ablations.log" ] && cat "$OUT/ablations.log"
[ -f "$OUT/bench-polyhedra.log" ] && cat "$OUT/bench-polyhedra.log"
