#!/usr/bin/env python3
"""Draws bench/narrow-phase.csv (steps/s of the flat and dynamic narrow
phases against N, per shape and packing) as a log-log SVG chart with one
panel per packing, with the standard library only: bench/narrow-phase.svg.

    usage: scripts/narrow-phase-chart.py [CSV] [SVG]
"""
import csv
import math
import sys

src = sys.argv[1] if len(sys.argv) > 1 else "bench/narrow-phase.csv"
dst = sys.argv[2] if len(sys.argv) > 2 else "bench/narrow-phase.svg"
rows = list(csv.DictReader(open(src)))
series = {}
for r in rows:
    key = (r["packing"], r["shape"], r["narrow_phase"])
    series.setdefault(key, []).append((int(r["n"]), float(r["steps_per_s"])))
packings = sorted({k[0] for k in series}, reverse=True)  # "loose fall", "dense bed"

# Room below each panel for its axis label and a legend line per series.
per_panel = max(sum(1 for k in series if k[0] == p) for p in packings)
PW, L, R, T = 520, 80, 20, 50
B = 80 + 15 * per_panel
H = 380 + B
W = len(packings) * PW
xs = [n for s in series.values() for n, _ in s]
ys = [v for s in series.values() for _, v in s]
x0, x1 = math.floor(math.log10(min(xs))), math.ceil(math.log10(max(xs)))
y0, y1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
if x1 == x0:
    x1 += 1
if y1 == y0:
    y1 += 1
colours = {
    "8-face prisms": "#1f77b4",
    "16-face pebbles": "#2ca02c",
    "32-face pebbles": "#d62728",
}
title = "Polyhedron narrow phase on the GPU: steps/s against N (solid: dynamic, dotted: split, dashed: flat)"
out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="DejaVu Sans Mono, monospace" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<text x="{L}" y="22" font-size="14">{title}</text>']
for p, packing in enumerate(packings):
    ox = p * PW

    def px(n):
        return ox + L + (math.log10(n) - x0) / (x1 - x0) * (PW - L - R)

    def py(v):
        return H - B - (math.log10(v) - y0) / (y1 - y0) * (H - T - B)

    out.append(f'<text x="{ox + L}" y="{T - 8}" font-size="13">{packing}</text>')
    for e in range(x0, x1 + 1):
        x = px(10 ** e)
        out.append(f'<line x1="{x}" y1="{T}" x2="{x}" y2="{H - B}" stroke="#ddd"/>')
        out.append(f'<text x="{x}" y="{H - B + 18}" text-anchor="middle">1e{e}</text>')
    for e in range(y0, y1 + 1):
        y = py(10 ** e)
        out.append(f'<line x1="{ox + L}" y1="{y}" x2="{ox + PW - R}" y2="{y}" stroke="#ddd"/>')
        out.append(f'<text x="{ox + L - 8}" y="{y + 4}" text-anchor="end">1e{e}</text>')
    out.append(f'<text x="{ox + (L + PW - R) / 2}" y="{H - B + 38}" text-anchor="middle">particles N</text>')
    out.append(f'<text x="{ox + 18}" y="{(T + H - B) / 2}" transform="rotate(-90 {ox + 18} {(T + H - B) / 2})" text-anchor="middle">steps/s</text>')
    legend_y = H - B + 62
    for (pk, shape, phase), pts in sorted(series.items()):
        if pk != packing:
            continue
        pts.sort()
        c = colours.get(shape, "black")
        dash = {"dynamic": "", "split": ' stroke-dasharray="2 3"'}.get(phase, ' stroke-dasharray="6 4"')
        path = " ".join(f"{px(n):.1f},{py(v):.1f}" for n, v in pts)
        out.append(f'<polyline points="{path}" fill="none" stroke="{c}" stroke-width="2"{dash}/>')
        for n, v in pts:
            out.append(f'<circle cx="{px(n):.1f}" cy="{py(v):.1f}" r="3.5" fill="{c}"/>')
        out.append(f'<line x1="{ox + L}" y1="{legend_y}" x2="{ox + L + 30}" y2="{legend_y}" stroke="{c}" stroke-width="2"{dash}/>')
        out.append(f'<text x="{ox + L + 38}" y="{legend_y + 4}">{shape}, {phase}</text>')
        legend_y += 15
out.append("</svg>")
open(dst, "w").write("\n".join(out) + "\n")
print(f"wrote {dst} ({len(series)} series)")
