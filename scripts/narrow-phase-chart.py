#!/usr/bin/env python3
"""Draws bench/narrow-phase.csv (steps/s of the flat and dynamic narrow
phases against N, per shape and packing) as a log-log SVG chart, with the
standard library only: bench/narrow-phase.svg.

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
    key = (r["shape"], r["packing"], r["narrow_phase"])
    series.setdefault(key, []).append((int(r["n"]), float(r["steps_per_s"])))

W, H = 1120, 560
L, R, T, B = 80, 400, 40, 60
xs = [n for s in series.values() for n, _ in s]
ys = [v for s in series.values() for _, v in s]
x0, x1 = math.floor(math.log10(min(xs))), math.ceil(math.log10(max(xs)))
y0, y1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
if x1 == x0:
    x1 += 1
if y1 == y0:
    y1 += 1

def px(n):
    return L + (math.log10(n) - x0) / (x1 - x0) * (W - L - R)

def py(v):
    return H - B - (math.log10(v) - y0) / (y1 - y0) * (H - T - B)

colours = {
    "8-face prisms": "#1f77b4",
    "16-face pebbles": "#2ca02c",
    "32-face pebbles": "#d62728",
}
out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="DejaVu Sans Mono, monospace" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<text x="{L}" y="22" font-size="14">Polyhedron narrow phase on the GPU: steps/s against N (solid: dynamic, dashed: flat; o loose fall, ■ dense bed)</text>']
for e in range(x0, x1 + 1):
    x = px(10 ** e)
    out.append(f'<line x1="{x}" y1="{T}" x2="{x}" y2="{H - B}" stroke="#ddd"/>')
    out.append(f'<text x="{x}" y="{H - B + 18}" text-anchor="middle">1e{e}</text>')
for e in range(y0, y1 + 1):
    y = py(10 ** e)
    out.append(f'<line x1="{L}" y1="{y}" x2="{W - R}" y2="{y}" stroke="#ddd"/>')
    out.append(f'<text x="{L - 8}" y="{y + 4}" text-anchor="end">1e{e}</text>')
out.append(f'<text x="{(L + W - R) / 2}" y="{H - 15}" text-anchor="middle">particles N</text>')
out.append(f'<text x="18" y="{(T + H - B) / 2}" transform="rotate(-90 18 {(T + H - B) / 2})" text-anchor="middle">steps/s</text>')
legend_y = T + 10
for (shape, packing, phase), pts in sorted(series.items()):
    pts.sort()
    c = colours.get(shape, "black")
    dash = "" if phase == "dynamic" else ' stroke-dasharray="6 4"'
    path = " ".join(f"{px(n):.1f},{py(v):.1f}" for n, v in pts)
    out.append(f'<polyline points="{path}" fill="none" stroke="{c}" stroke-width="2"{dash}/>')
    for n, v in pts:
        if packing == "dense bed":
            out.append(f'<rect x="{px(n) - 4:.1f}" y="{py(v) - 4:.1f}" width="8" height="8" fill="{c}"/>')
        else:
            out.append(f'<circle cx="{px(n):.1f}" cy="{py(v):.1f}" r="4" fill="white" stroke="{c}" stroke-width="2"/>')
    out.append(f'<line x1="{W - R + 15}" y1="{legend_y}" x2="{W - R + 45}" y2="{legend_y}" stroke="{c}" stroke-width="2"{dash}/>')
    out.append(f'<text x="{W - R + 52}" y="{legend_y + 4}">{shape}, {packing}, {phase}</text>')
    legend_y += 18
out.append("</svg>")
open(dst, "w").write("\n".join(out) + "\n")
print(f"wrote {dst} ({len(series)} series)")
