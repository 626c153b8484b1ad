#!/usr/bin/env python3
"""The box scene of issue 27, for blaze and LAMMPS from one placement.

N spheres of r = 1 mm (2,500 kg/m^3) at random, without overlap, at a
volume fraction of 0.26 in a closed cube (6 walls), at rest under gravity;
K_N = 696 N/m, e = 0.5 between spheres, mu = 0.5, tangential history
(k_t = 2/7 K_N, gamma_t = gamma_n / 2), dt = 1e-5 s.

LAMMPS' gran/hooke/history takes one damping rate gamma_n for every
contact, spheres and walls: with a wall's effective mass m (a sphere's is
m/2) that rate gives a wall restitution of its own, which blaze's wall
contact is given, so that both codes damp the same.

Writes DIR/box.data, DIR/in.box (LAMMPS) and DIR/box.toml (blaze).
Usage: gen.py N STEPS DIR [SEED]
"""
import math
import os
import random
import sys

R, RHO, K, E, MU, DT, PHI, SKIN = 1e-3, 2500.0, 696.0, 0.5, 0.5, 1e-5, 0.26, 5e-4


def place(n, side, seed):
    """Random sequential addition on a grid of cells one diameter wide."""
    rng = random.Random(seed)
    cell = 2 * R
    m = max(1, int(side / cell))
    grid = {}
    pts = []
    lo, hi = R * 1.0001, side - R * 1.0001
    while len(pts) < n:
        p = [rng.uniform(lo, hi) for _ in range(3)]
        c = tuple(min(m - 1, int(x / cell)) for x in p)
        ok = True
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for q in grid.get((c[0] + dx, c[1] + dy, c[2] + dz), ()):
                        if sum((a - b) ** 2 for a, b in zip(p, q)) < (2 * R) ** 2 * 1.0002:
                            ok = False
                            break
        if ok:
            grid.setdefault(c, []).append(p)
            pts.append(p)
    return pts


def damping(e, m_eff):
    """LAMMPS' gamma_n (1/s) for restitution e at effective mass m_eff."""
    w0 = math.sqrt(K / m_eff)
    ln = -math.log(e)
    return 2 * w0 * ln / math.sqrt(math.pi ** 2 + ln ** 2)


def restitution(gamma_n, m_eff):
    w0 = math.sqrt(K / m_eff)
    b = gamma_n / 2
    return math.exp(-b * math.pi / math.sqrt(w0 * w0 - b * b))


def main():
    n, steps, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    os.makedirs(out, exist_ok=True)
    side = (n * 4 / 3 * math.pi * R ** 3 / PHI) ** (1 / 3)
    pts = place(n, side, seed)
    m = RHO * 4 / 3 * math.pi * R ** 3
    gn = damping(E, m / 2)
    e_wall = restitution(gn, m)
    with open(os.path.join(out, "box.data"), "w") as f:
        f.write(f"box scene, {n} spheres\n\n{n} atoms\n1 atom types\n\n")
        for a in "xyz":
            f.write(f"0 {side!r} {a}lo {a}hi\n")
        f.write("\nAtoms # sphere\n\n")
        for i, p in enumerate(pts):
            f.write(f"{i + 1} 1 {2 * R!r} {RHO!r} {p[0]!r} {p[1]!r} {p[2]!r}\n")
    with open(os.path.join(out, "in.box"), "w") as f:
        f.write(f"""# the box scene of issue 27 (bench/box/gen.py), {n} spheres, {steps} steps
units si
atom_style sphere
boundary f f f
comm_modify vel yes
newton off
read_data box.data
neighbor {SKIN!r} bin
neigh_modify delay 0 every 1 check yes
pair_style gran/hooke/history {K!r} NULL {gn!r} NULL {MU!r} 1
pair_coeff * *
fix walls all wall/gran hooke/history {K!r} NULL {gn!r} NULL {MU!r} 1 xplane 0.0 {side!r}
fix wallsy all wall/gran hooke/history {K!r} NULL {gn!r} NULL {MU!r} 1 yplane 0.0 {side!r}
fix wallsz all wall/gran hooke/history {K!r} NULL {gn!r} NULL {MU!r} 1 zplane 0.0 {side!r}
fix g all gravity 9.81 vector 0 0 -1
fix int all nve/sphere
timestep {DT!r}
compute rke all erotate/sphere
thermo_style custom step atoms ke c_rke
thermo {max(1, steps // 5)}
run {steps}
""")
    contacts = "\n".join(f"""{note}[[contact]]
materials = ["grain", "{other}"]
stiffness = {K!r}
restitution = {e!r}
friction = {MU!r}
tangential = "history"
""" for other, e, note in [("grain", E, ""), ("wall", e_wall, "# LAMMPS' one damping rate at a wall's effective mass\n")])
    with open(os.path.join(out, "box.toml"), "w") as f:
        f.write(f"""# the box scene of issue 27 (bench/box/gen.py), {n} spheres
[simulation]
name = "box-{n}"
dt = {DT!r}
steps = {steps}
gravity = [0.0, 0.0, -9.81]

[output]
stats_interval = {max(1, steps // 5)}
checkpoint_interval = "never"

[grid]
skin = {SKIN!r}

[[material]]
name = "grain"

[[material]]
name = "wall"

{contacts}
[[particle_type]]
name = "bead"
shape = "sphere"
radius = {R!r}
density = {RHO!r}
material = "grain"

[[wall]]
name = "box"
kind = "box"
min = [0.0, 0.0, 0.0]
max = [{side!r}, {side!r}, {side!r}]
material = "wall"

[[particles]]
type = "bead"
list = [
""")
        for p in pts:
            f.write(f"  {{ position = [{p[0]!r}, {p[1]!r}, {p[2]!r}] }},\n")
        f.write("]\n")


main()
