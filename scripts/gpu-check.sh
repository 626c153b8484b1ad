#!/usr/bin/env bash
# Runs on the GPU machine, from the repository root, with the binaries of
# scripts/stage-gpu.sh in .gpu/: GPU tests, validate, compute-sanitizer,
# then the benchmarks; prints a short table last. Logs go to $OUT.
#   usage: scripts/gpu-check.sh [quick|full|scenes|packing|final|hoppers|all|corn|pack|packcaps|profile|ab|abrows|laws|regs|twins]
# scenes: the GPU tests of walls and hoppers, then the marble and corn
# hoppers with frames and plots; packing: the million-polyhedra packing;
# final: the narrow phases' GPU tests, and flat against dynamic across N,
# shape and packing density (issue 5), few steps per size, under a
# deadline, one summary log; hoppers: the corn hopper with each narrow
# phase, then whole, then optionally the start of the million-prism packing;
# corn, pack: the corn hopper, or the next piece of the million-prism
# packing, each for LIMIT wall seconds; profile: Nsight Compute on the
# polyhedron pair kernel of a dense bed (split or flat); ab: another build's
# binary ($G/blaze-old.xz) against this one on dense prism beds; abrows:
# the same (and $G/blaze-mid.xz) on sphere and prism rows, after the GPU
# tests in TESTS; laws: the tangential laws' cost; regs:
# the dynamic module with its registers capped against uncapped;
# packcaps: the next pieces of the million-prism packing, the first few
# under each register cap, then on to END seconds under the fastest;
# twins: every staged test binary's GPU twins at once (or those in TESTS,
# each `name` or `name:filter`), each under TWIN_LIMIT seconds, into
# $OUT/tests.log with every failure's message (then abrows or laws may
# follow in the same call, with TESTS empty).
set -uo pipefail
mode="${1:-full}"
OUT="${OUT:-/tmp/blaze-gpu}"
mkdir -p "$OUT"
# Per-command logs; the device tool returns at most 8 files, so the modes
# that run many commands keep logs outside $OUT and tee one summary into it.
LOGS="$OUT"
# The binaries: .gpu/ unless G names another carried folder; a folder that
# must leave room for a packed checkpoint carries blaze.xz instead of blaze.
G="${G:-.gpu}"
# Any binary may come xz-packed (the embedded PTX is most of each).
for z in "$G"/blaze.xz "$G"/test-*.xz; do
  [ -f "$z" ] && [ ! -x "${z%.xz}" ] && xz -dc "$z" > "${z%.xz}" && chmod +x "${z%.xz}"
done
# The tests that run the binary (a run killed and resumed) take this one.
export BLAZE_BIN="$PWD/$G/blaze"
declare -a rows
run() { # name, command...
  local name="$1"; shift
  local t0=$(date +%s%N)
  "$@" >"$LOGS/$name.log" 2>&1
  local rc=$?
  local ms=$(( ($(date +%s%N) - t0) / 1000000 ))
  rows+=("$(printf '%-28s %-5s %6d.%03d s' "$name" "$([ $rc = 0 ] && echo ok || echo FAIL)" $((ms / 1000)) $((ms % 1000)))")
  echo "== $name: rc=$rc"; tail -n 25 "$LOGS/$name.log"
}
nvidia-smi -L
sweep() { # end: flat, dynamic and split across N, packing and shape, most
  # wanted first; none starts after `end` seconds of this script.
  for ns in 10000:100 1000000:4 100000:20; do
    for packing in dense loose; do
      for shape in polyhedron pebble32 pebble16; do
        for np in flat dynamic split; do
          [ "$SECONDS" -lt "$1" ] || continue
          # A loose fall is timed once the particles meet (after 300 steps
          # at every N); a dense bed is in contact from the start.
          warm=2; [ $packing = loose ] && warm=300
          run bench-$shape-$packing-$np-${ns%%:*} timeout 40 $G/blaze bench --device gpu --shape $shape \
            --packing $packing --narrow-phase $np --n ${ns%%:*} --steps ${ns##*:} --warmup $warm
        done
      done
    done
  done
}
keep() { # copy a run's plots and a few frames into $OUT/NAME-visuals
  local d="$1" name="$2"; mkdir -p "$OUT/$name-visuals"
  cp -r "$d/plots" "$OUT/$name-visuals/" 2>/dev/null
  ls "$d/frames"/*.png 2>/dev/null | awk 'NR % 3 == 1' | head -n 8 | xargs -r -I{} cp {} "$OUT/$name-visuals/"
  cp "$d/stats.csv" "$OUT/$name-visuals/" 2>/dev/null
}
piece() { # name scene wall-seconds: the next piece of a long scene. The
  # pieces live in .gpu-work/, where a piece resumes from the last one of
  # the same command; a later call, even on the same warm machine, finds
  # .gpu-work/ gone (seen 2026-12-16), so it resumes from a carried seed
  # (below). Each piece is cut cleanly by --wall-limit; frames
  # every 10,000 steps, VTK only at the end of a piece.
  local name="$1" scene="$2" limit="$3"
  [ "$limit" -gt 60 ] || return 0
  mkdir -p .gpu-work
  sed -e 's/^frame_interval = .*/frame_interval = 10000/' -e 's/^vtk_interval = .*/vtk_interval = 1000000/' \
      "$scene" > "/tmp/$name.toml"
  local last=$(ls -d .gpu-work/$name-* 2>/dev/null | sort -V | tail -n 1)
  local k=$(( $(ls -d .gpu-work/$name-* 2>/dev/null | wc -l) + 1 ))
  # With no piece here yet, a checkpoint carried in $G/NAME-seed/ (its
  # final.csv and stats.csv, or those packed by scripts/checkpoint-pack.py,
  # from an earlier session or the CPU) starts it.
  if [ -z "$last" ] && [ -f "$G/$name-seed/rows" ]; then
    python3 scripts/checkpoint-pack.py unpack "$G/$name-seed" .gpu-work/$name-0 && last=.gpu-work/$name-0
  fi
  [ -z "$last" ] && [ -f "$G/$name-seed/final.csv" ] && last="$G/$name-seed"
  local from=(); [ -n "$last" ] && [ -f "$last/final.csv" ] && from=(--resume "$last")
  run $name-$k timeout $(( limit + 120 )) $G/blaze run "/tmp/$name.toml" \
    --out .gpu-work/$name-$k --device gpu --narrow-phase dynamic --wall-limit "$limit" "${from[@]}"
  mkdir -p "$OUT/$name"
  cp .gpu-work/$name-$k/stats.csv "$OUT/$name/" 2>/dev/null
  # Only the newest frame: the tool returns at most 8 files, and a piece's
  # stats.csv and rows matter more (packcaps' segments once crowded them
  # out with a frame each, 2026-12-16).
  rm -f "$OUT/$name"/frame_*.png
  cp "$(ls .gpu-work/$name-$k/frames/*.png 2>/dev/null | sort | tail -n 1)" "$OUT/$name/" 2>/dev/null
  # The checkpoint comes back for a later session: as it is where small
  # enough (the corn hopper's is 2.3 MB), else packed (the million-prism
  # packing's 200 MB as about 45 MB of parts; the tool returns at most 8
  # files, so then no plots: `blaze plot` draws them from stats.csv here).
  local size=$(stat -c %s .gpu-work/$name-$k/final.csv 2>/dev/null || echo 0)
  if [ "$size" -gt 0 ] && [ "$size" -lt 16000000 ]; then
    cp .gpu-work/$name-$k/final.csv "$OUT/$name/"
    cp .gpu-work/$name-$k/plots/*.png "$OUT/$name/" 2>/dev/null
  elif [ "$size" -gt 0 ] && [ "${PACK:-1}" = 1 ]; then
    # PACK=0 skips this, for a last piece whose checkpoint is not needed.
    python3 scripts/checkpoint-pack.py pack .gpu-work/$name-$k "$OUT/$name" 15
  fi
}
profile() { # shape [phase]: Nsight Compute on the polyhedron pair kernel
  # of a dense bed of 10^5: the split phase's pair blocks by default (ncu
  # does not profile device-launched grids, so not the dynamic children),
  # or the flat contact kernel.
  local phase="${2:-split}" k=blaze_contacts_split_pairs
  [ "$phase" = flat ] && k=blaze_contacts_poly
  local ncu=$(command -v ncu || ls /usr/local/cuda/bin/ncu /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -n 1)
  run profile-$1-$phase timeout 150 "${ncu:-ncu}" -k regex:$k --launch-skip 3 --launch-count 1 \
    --section SpeedOfLight --section Occupancy --section LaunchStats \
    --section MemoryWorkloadAnalysis --section WarpStateStats --section ComputeWorkloadAnalysis \
    $G/blaze bench --device gpu --shape "$1" --packing dense --narrow-phase $phase \
    --n 100000 --steps 3 --warmup 2
  grep -v '^==PROF==' "$LOGS/profile-$1-$phase.log" | tail -n 120
}
corn() { piece corn scenes/corn-hopper.toml "$1"; }
pack() { piece gp scenes/gravity-packing.toml "$1"; }
use_cap() { # none or N: the dynamic module's register cap for what follows
  export BLAZE_MAX_REGISTERS=$1
}
benches_then_piece() { # prefix default-piece: after a mode's benches,
  # (END > 0) the next piece of PIECE until END seconds, then the summary,
  # each bench's result line and the pieces' last lines; exits.
  [ "${END:-0}" -gt 0 ] && ${PIECE:-$2} "$(( END - SECONDS - 25 ))"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  for f in "$LOGS"/$1-*.log; do echo "$(basename $f .log): $(grep -h "gravity packing" $f)"; done
  grep -h "^done\|^stopped\|error" "$LOGS"/corn-*.log "$LOGS"/gp-*.log 2>/dev/null
  exit 0
}
if [ "$mode" = twins ]; then
  # In parallel: one GPU runs them all in about the longest one's time.
  LOGS=/tmp/blaze-twins; mkdir -p "$LOGS"
  specs="${TESTS:-$(ls "$G" | sed -n 's/^test-\([a-z_]*\)$/\1/p')}"
  pids=()
  for spec in $specs; do
    t=${spec%%:*}; filter=""; [ "$spec" != "$t" ] && filter=${spec#*:}
    ( timeout "${TWIN_LIMIT:-200}" "$G/test-$t" $filter --ignored --test-threads=1 > "$LOGS/$t.log" 2>&1
      echo "rc=$?" >> "$LOGS/$t.log" ) &
    pids+=($!)
  done
  wait "${pids[@]}"
  for f in "$LOGS"/*.log; do
    echo "=== $(basename "$f" .log)"
    # The outcome lines, and each failure's message (the lines after its
    # "panicked at", up to the backtrace).
    awk '/^test .*(ok|FAILED)$|^test result|^rc=/ {print; next}
         /stack backtrace/ {p = 0} /panicked at/ {p = 4} p > 0 {print; p--}' "$f"
  done > "$OUT/tests.log"
  echo "twins done at $SECONDS s" >> "$OUT/tests.log"
  exit 0
fi
if [ "$mode" = profile ]; then
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  for shape in ${SHAPES:-polyhedron pebble16}; do profile $shape ${PHASE:-split}; done
  exit 0
fi
if [ "$mode" = abrows ]; then
  # Another build's binary ($G/blaze-old.xz) against this one, interleaved
  # REPS times, on AB_ROWS (shape:packing:N:steps:warmup each); first the
  # GPU tests named in TESTS (test binaries of scripts/stage-gpu.sh).
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  xz -dc "$G/blaze-old.xz" > /tmp/blaze-old && chmod +x /tmp/blaze-old
  # A third build between the two, when carried ($G/blaze-mid.xz).
  builds="old new"
  if [ -f "$G/blaze-mid.xz" ]; then
    xz -dc "$G/blaze-mid.xz" > /tmp/blaze-mid && chmod +x /tmp/blaze-mid
    builds="old mid new"
  fi
  run info $G/blaze info
  for t in ${TESTS:-}; do
    run test-$t timeout 240 $G/test-$t --ignored --test-threads=1
  done
  for rep in $(seq "${REPS:-2}"); do
    for row in ${AB_ROWS:-sphere:loose:100000:400:20 sphere:loose:1000000:60:10 polyhedron:dense:1000000:20:3}; do
      IFS=: read -r shape packing n steps warm <<< "$row"
      for b in $builds; do
        exe=$G/blaze; [ $b != new ] && exe=/tmp/blaze-$b
        run ab-$b-$shape-$packing-$n-$rep timeout 150 $exe bench --device gpu --shape "$shape" \
          --packing "$packing" --n "$n" --steps "$steps" --warmup "$warm"
      done
    done
  done
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  for f in "$LOGS"/ab-*.log; do echo "$(basename "$f" .log): $(grep -h "gravity packing" "$f")"; done
  exit 0
fi
if [ "$mode" = laws ]; then
  # The tangential laws' cost: viscous, history, history + rolling, on
  # LAW_ROWS (shape:packing:N:steps:warmup:laws, laws joined by +).
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/laws.log") 2>&1
  for rep in $(seq "${REPS:-1}"); do
    for row in ${LAW_ROWS:-sphere:loose:1000000:60:10:viscous+history+rolling polyhedron:dense:1000000:20:3:viscous+history}; do
      IFS=: read -r shape packing n steps warm laws <<< "$row"
      for law in ${laws//+/ }; do
        run law-$law-$shape-$packing-$n-$rep timeout 150 $G/blaze bench --device gpu --shape "$shape" \
          --packing "$packing" --n "$n" --steps "$steps" --warmup "$warm" --tangential "$law"
      done
    done
  done
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  for f in "$LOGS"/law-*.log; do echo "$(basename "$f" .log): $(grep -h "gravity packing" "$f")"; done
  exit 0
fi
if [ "$mode" = ab ]; then
  # Another build's binary, carried xz-packed as $G/blaze-old.xz, against
  # this one on dense prism beds with each narrow phase; then (END > 0)
  # the next piece of PIECE until END seconds.
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  xz -dc "$G/blaze-old.xz" > /tmp/blaze-old && chmod +x /tmp/blaze-old
  for ns in ${AB_SIZES:-100000:20 1000000:4}; do
    for np in flat dynamic; do
      for b in old new; do
        exe=$G/blaze; [ $b = old ] && exe=/tmp/blaze-old
        run ab-$b-$np-${ns%%:*} timeout 60 $exe bench --device gpu --shape ${AB_SHAPE:-polyhedron} \
          --packing dense --narrow-phase $np --n ${ns%%:*} --steps ${ns##*:} --warmup 2
      done
    done
  done
  benches_then_piece ab corn
fi
if [ "$mode" = regs ]; then
  # The dynamic module with its registers capped (BLAZE_MAX_REGISTERS)
  # against uncapped, on dense beds of 10^5 and 10^6; then (END > 0) the
  # next piece of PIECE until END seconds.
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  for shape in ${SHAPES:-polyhedron pebble16}; do
    for ns in ${REG_SIZES:-100000:20 1000000:4}; do
      for cap in ${CAPS:-none 168 128 96}; do
        use_cap $cap
        run regs-$shape-${ns%%:*}-$cap timeout 60 $G/blaze bench --device gpu \
          --shape $shape --packing dense --narrow-phase dynamic --n ${ns%%:*} --steps ${ns##*:} --warmup 2
      done
    done
  done
  unset BLAZE_MAX_REGISTERS # the piece at the binary's default cap
  benches_then_piece regs pack
fi
if [ "$mode" = packcaps ]; then
  # The settled bed itself as the benchmark of BLAZE_MAX_REGISTERS: a piece
  # of SEG wall seconds under each of CAPS, each resuming from the last, so
  # that no step is spent on measuring alone; then the rest until END
  # seconds under the cap whose rate over its last half minute was highest.
  # Segments longer than 60 s give one progress line clear of start-up.
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  best=none; best_rate=0
  for cap in ${CAPS:-none 128 96}; do
    use_cap $cap
    PACK=0 pack "${SEG:-65}"
    log=$(ls -t "$LOGS"/gp-*.log | head -n 1)
    rate=$(grep -h "over the last" "$log" | tail -n 1 | sed -E 's/.*\): ([0-9.]+) steps\/s.*/\1/')
    echo "cap $cap: ${rate:-no rate} steps/s over the segment's last progress window"
    if [ -n "$rate" ] && awk -v a="$rate" -v b="$best_rate" 'BEGIN { exit !(a > b) }'; then
      best=$cap; best_rate=$rate
    fi
  done
  echo "fastest: cap $best at $best_rate steps/s"
  use_cap $best
  pack "$(( ${END:-580} - SECONDS - 25 ))"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "over the last" "$LOGS"/gp-*.log | tail -n 3
  grep -h "^done\|^stopped\|error" "$LOGS"/gp-*.log 2>/dev/null
  exit 0
fi
if [ "$mode" = corn ] || [ "$mode" = pack ]; then
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  $mode "${LIMIT:-540}"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "^done\|^stopped\|error" "$LOGS"/corn-*.log "$LOGS"/gp-*.log 2>/dev/null
  exit 0
fi
if [ "$mode" = scenes ]; then
  run test-mesh-gpu $G/test-mesh --ignored --test-threads=1
  run test-failure-modes $G/test-failure_modes
  run beverloo-gpu $G/blaze validate --case hopper-beverloo --device gpu
  run marble-hopper $G/blaze run scenes/marble-hopper.toml --out "$OUT/marble" --device gpu --quiet
  keep "$OUT/marble" marble; rm -rf "$OUT/marble/vtk"
  run corn-hopper $G/blaze run scenes/corn-hopper.toml --out "$OUT/corn" --device gpu --quiet
  keep "$OUT/corn" corn; rm -rf "$OUT/corn/vtk" "$OUT/corn/frames"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "^done" "$OUT"/marble-hopper.log "$OUT"/corn-hopper.log
  cat "$OUT"/beverloo-gpu.log
  exit 0
fi
if [ "$mode" = final ]; then
  # The narrow phases' GPU tests, then flat against dynamic across N, shape
  # and packing density, each bounded in time, most wanted first so that
  # the deadline cuts the least useful runs.
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  run test-ptx $G/test-ptx
  run test-dynamic-gpu $G/test-dynamic --ignored --test-threads=1
  run test-mesh-gpu $G/test-mesh --ignored --test-threads=1
  run test-restart-gpu $G/test-restart --ignored --test-threads=1
  sweep "${DEADLINE:-520}"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "gravity packing" "$LOGS"/bench-*.log
  exit 0
fi
if [ "$mode" = all ]; then
  # One call for when device time is short: the narrow phases' GPU test,
  # the sweep until SWEEP_END seconds, the restart's and the mesh walls'
  # GPU tests, the prisms' contact kernel profiled (PROFILE=1), then
  # (END > 0) the next piece of PIECE (corn or pack) until END seconds.
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  run test-ptx $G/test-ptx
  run test-dynamic-gpu timeout 240 $G/test-dynamic --ignored --test-threads=1
  sweep "${SWEEP_END:-330}"
  run test-restart-gpu timeout 40 $G/test-restart --ignored --test-threads=1
  run test-mesh-gpu timeout 60 $G/test-mesh --ignored --test-threads=1
  [ "${PROFILE:-0}" = 1 ] && profile polyhedron > /dev/null
  [ "${END:-0}" -gt 0 ] && ${PIECE:-corn} "$(( END - SECONDS - 25 ))"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "gravity packing" "$LOGS"/bench-*.log
  grep -h "^done\|^stopped\|error" "$LOGS"/corn-*.log "$LOGS"/gp-*.log 2>/dev/null
  [ "${PROFILE:-0}" = 1 ] && cp "$LOGS"/profile-polyhedron-*.log "$OUT/"
  exit 0
fi
if [ "$mode" = hoppers ]; then
  # The corn hopper: 0.1 s with each narrow phase, then the whole 5 s with
  # the dynamic one (bounded by CORN_LIMIT seconds); then the million-prism
  # packing for PACKING_LIMIT seconds, if any.
  LOGS=/tmp/blaze-logs; mkdir -p "$LOGS"
  exec > >(tee "$OUT/summary.log") 2>&1
  sed -e 's/^duration = 5.0/duration = 0.1/' -e 's/^frame_interval = .*/frame_interval = 100000/' \
      -e 's/^vtk_interval = .*/vtk_interval = 100000/' scenes/corn-hopper.toml > /tmp/corn-short.toml
  for np in flat dynamic; do
    run corn-short-$np timeout 60 $G/blaze run /tmp/corn-short.toml --out "/tmp/corn-$np" --device gpu --quiet --narrow-phase $np
  done
  sed -e 's/^frame_interval = .*/frame_interval = 10000/' -e 's/^vtk_interval = .*/vtk_interval = 100000/' \
      scenes/corn-hopper.toml > /tmp/corn.toml
  [ "${CORN_LIMIT:-300}" -gt 0 ] && run corn-hopper timeout "${CORN_LIMIT:-300}" $G/blaze run /tmp/corn.toml --out /tmp/corn --device gpu --quiet --narrow-phase dynamic
  mkdir -p "$OUT/corn"
  cp /tmp/corn/stats.csv "$OUT/corn/" 2>/dev/null
  cp /tmp/corn/plots/discharge*.png "$OUT/corn/" 2>/dev/null
  for f in 00010000 00030000 00050000; do cp "/tmp/corn/frames/frame_$f.png" "$OUT/corn/" 2>/dev/null; done
  if [ "${PACKING_LIMIT:-0}" -gt 0 ]; then
    run gravity-packing timeout "$PACKING_LIMIT" $G/blaze run scenes/gravity-packing.toml --out /tmp/gp --device gpu --narrow-phase dynamic
    tail -c 3000 "$LOGS/gravity-packing.log"
  fi
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "^done\|error" "$LOGS"/corn-*.log
  exit 0
fi
if [ "$mode" = hoppers-packing ]; then
  run marble-hopper $G/blaze run scenes/marble-hopper.toml --out "$OUT/marble" --device gpu --quiet
  keep "$OUT/marble" marble; rm -rf "$OUT/marble"
  run corn-hopper $G/blaze run scenes/corn-hopper.toml --out "$OUT/corn" --device gpu --quiet
  keep "$OUT/corn" corn; rm -rf "$OUT/corn"
  run gravity-packing $G/blaze run scenes/gravity-packing.toml --out "$OUT/gp" --device gpu --quiet
  keep "$OUT/gp" gravity-packing; rm -rf "$OUT/gp"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "^done\|error" "$OUT"/marble-hopper.log "$OUT"/corn-hopper.log "$OUT"/gravity-packing.log
  exit 0
fi
if [ "$mode" = packing ]; then
  run gravity-packing $G/blaze run scenes/gravity-packing.toml --out "$OUT/gp" --device gpu --quiet
  keep "$OUT/gp" gravity-packing; rm -rf "$OUT/gp/frames"
  echo; echo "== summary"; printf '%s\n' "${rows[@]}"
  grep -h "^done" "$OUT"/gravity-packing.log
  exit 0
fi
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
