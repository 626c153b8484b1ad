#!/usr/bin/env python3
"""Turns the rows of `blaze bench` tables (read from logs on stdin, for
example scripts/gpu-check.sh's summary.log) into bench/narrow-phase.csv's
format on stdout, one row per distinct run (the last one seen wins).

    usage: scripts/bench-rows.py < summary.log > bench/narrow-phase.csv
"""
import re
import sys

ROW = re.compile(
    r"^gravity packing, (?P<shape>.+?), (?P<packing>loose fall|dense bed)\s+"
    r"(?P<phase>flat|dynamic|split)\s+(?P<n>\d+)\s+(?P<steps>\d+)\s+(?P<wall>[\d.]+)\s+"
    r"(?P<sps>[\d.]+)\s+(?P<psps>[\d.e+-]+)\s+(?P<z>[\d.]+)"
)
rows = {}
for line in sys.stdin:
    m = ROW.match(line.strip())
    if m:
        key = (m["shape"], m["packing"], m["phase"], int(m["n"]))
        rows[key] = m
print("shape,packing,narrow_phase,n,steps,wall_s,steps_per_s,particle_steps_per_s,coordination")
for key in sorted(rows):
    m = rows[key]
    print(",".join([m["shape"], m["packing"], m["phase"], m["n"], m["steps"], m["wall"],
                    m["sps"], m["psps"], m["z"]]))
