#!/usr/bin/env bash
# Runs every shipped scene on the CPU with two binaries (long scenes cut by
# --until) and `blaze validate --device cpu` with each, then compares the
# outputs byte for byte: for a change that must not change any result.
#   usage: scripts/compare-scenes.sh OLD_BINARY NEW_BINARY WORKDIR
set -u
old=$1; new=$2; work=$3
cd "$(dirname "$0")/.."
declare -A until=([corn-hopper]=0.02 [gravity-packing-small]=0.00225 [gravity-packing]=0.0000675 [mixed-packing]=0.1 [polyhedra-packing]=0.05)
scenes="free-fall-drag impact sanitizer packing marble-hopper mixed-packing polyhedra-packing corn-hopper gravity-packing-small gravity-packing"
for side in old new; do
  bin=$old; [ $side = new ] && bin=$new
  mkdir -p "$work/$side"
  for s in $scenes; do
    u=(); [ -n "${until[$s]:-}" ] && u=(--until "${until[$s]}")
    rm -rf "${work:?}/$side/$s"
    "$bin" run "scenes/$s.toml" --out "$work/$side/$s" --device cpu --quiet "${u[@]}" > "$work/$side/$s.log" 2>&1
  done
  "$bin" validate --device cpu > "$work/$side/validate.txt" 2>&1
done
status=0
for s in $scenes; do
  for f in stats.csv final.csv trace.csv; do
    [ -f "$work/old/$s/$f" ] || continue
    if cmp -s "$work/old/$s/$f" "$work/new/$s/$f"; then echo "same  $s/$f"; else echo "DIFF  $s/$f"; status=1; fi
  done
done
if cmp -s "$work/old/validate.txt" "$work/new/validate.txt"; then echo "same  validate"; else echo "DIFF  validate"; status=1; fi
exit $status
