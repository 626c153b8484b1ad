#!/usr/bin/env python3
"""Packs a run's checkpoint (final.csv + stats.csv) small enough to travel
to and from the device machine, and unpacks it again, exactly.

A million-particle final.csv is about 200 MB of text, over what the device
tool returns (16 MiB a file, 64 MiB in all) or carries in (64 MiB). The
values of an f32 run (blaze's default precision, on either backend) are
f32 numbers printed to ten significant digits, so they are stored here as
f32, column by column, byte-shuffled and xz-compressed, in parts of at most
PART bytes: about 50 MB for 10^6 particles. The positions are f64 (an
f32 position and its compensation's carry, summed), printed in their
shortest form, and stored as f64. Unpacking prints every value as blaze
does (`{:.9e}`, `{:e}` for positions), which gives back final.csv byte for
byte; packing refuses a file whose values are not so (an f64 run's, or one
written before positions were compensated), rather than round them.

  checkpoint-pack.py pack RUN_DIR PACK_DIR [PART_MIB]
  checkpoint-pack.py unpack PACK_DIR RUN_DIR
"""
import array
from decimal import Decimal
import lzma
import os
import shutil
import subprocess
import sys

HEADER = ("id,type,x_m,y_m,z_m,vx_m_per_s,vy_m_per_s,vz_m_per_s,qw,qx,qy,qz,"
          "wx_rad_per_s,wy_rad_per_s,wz_rad_per_s")
INTS = 2  # id and type are u32; the rest f32, but for the positions, f64
POS = (2, 3, 4)


def width(k):
    return 8 if k in POS else 4


def fail(msg):
    sys.exit(f"checkpoint-pack: {msg}")


def blaze_float(x):
    """Rust's `{:.9e}` of an f64: no '+' and no leading zeros in the exponent."""
    m, e = f"{x:.9e}".split("e")
    return f"{m}e{int(e)}"


def rust_shortest(x):
    """Rust's `{:e}` of an f64: the shortest digits that read back as x
    (Python's repr gives the same), as d.ddde<exp>."""
    sign = "-" if x < 0 or (x == 0 and str(x).startswith("-")) else ""
    t = Decimal(repr(abs(x))).normalize().as_tuple()
    digits = "".join(map(str, t.digits))
    exp = t.exponent + len(digits) - 1
    mant = digits[0] + ("." + digits[1:] if len(digits) > 1 else "")
    return f"{sign}{mant}e{exp}"


def f32(x):
    return array.array("f", [x])[0]


def compress(raw):
    """xz at preset 6: through xz(1) on all cores where it is installed
    (4 MiB blocks, so that a 60 MB checkpoint keeps 16 cores busy; the
    multi-block stream decompresses with lzma all the same), else on one
    core through lzma, which took 39 of the 54 s of a 10^6 pack."""
    if shutil.which("xz"):
        done = subprocess.run(["xz", "-T0", "-6", "--block-size=4MiB", "-c"], input=raw, capture_output=True)
        if done.returncode == 0:
            return done.stdout
    return lzma.compress(raw, preset=6)


def pack(run, dest, part_mib):
    src = os.path.join(run, "final.csv")
    with open(src) as f:
        lines = f.read().split("\n")
    if lines[0] != HEADER:
        fail(f"{src}: line 1: expected the header {HEADER!r}")
    rows = [l for l in lines[1:] if l]
    cols = [array.array("I" if k < INTS else "d" if k in POS else "f") for k in range(15)]
    for n, line in enumerate(rows, start=2):
        fields = line.split(",")
        if len(fields) != 15:
            fail(f"{src}: line {n}: {len(fields)} fields, expected 15")
        for k, s in enumerate(fields):
            if k < INTS:
                cols[k].append(int(s))
                continue
            if k in POS:
                v = float(s)
                if rust_shortest(v) != s:
                    fail(f"{src}: line {n}, column {HEADER.split(',')[k]}: {s} is not a position as "
                         "blaze writes it (a checkpoint written before positions were compensated?)")
                cols[k].append(v)
                continue
            v = f32(float(s))
            if blaze_float(v) != s:
                fail(f"{src}: line {n}, column {HEADER.split(',')[k]}: {s} is not an f32 "
                     "value (an f64 run's checkpoint does not pack without rounding)")
            cols[k].append(v)
    raw = bytearray()
    for k, c in enumerate(cols):
        b, w = c.tobytes(), width(k)
        for i in range(w):  # byte-shuffled: exponents together compress better
            raw += b[i::w]
    blob = compress(bytes(raw))
    os.makedirs(dest, exist_ok=True)
    part = part_mib * 1024 * 1024
    for i in range(0, len(blob), part):
        with open(os.path.join(dest, f"final.{i // part:02d}.xz"), "wb") as f:
            f.write(blob[i:i + part])
    shutil.copy(os.path.join(run, "stats.csv"), os.path.join(dest, "stats.csv"))
    with open(os.path.join(dest, "rows"), "w") as f:
        f.write(f"{len(rows)}\n")
    print(f"{src}: {len(rows)} particles, {os.path.getsize(src)} bytes -> "
          f"{len(blob)} bytes in {(len(blob) + part - 1) // part} parts under {dest}")


def unpack(src, run):
    with open(os.path.join(src, "rows")) as f:
        n = int(f.read())
    parts = sorted(p for p in os.listdir(src) if p.startswith("final.") and p.endswith(".xz"))
    blob = b"".join(open(os.path.join(src, p), "rb").read() for p in parts)
    raw = lzma.decompress(blob)
    row_bytes = sum(width(k) for k in range(15))
    if len(raw) != row_bytes * n:
        fail(f"{src}: {len(raw)} bytes unpacked, expected {row_bytes * n} for {n} particles "
             "(a part missing?)")
    cols, at = [], 0
    for k in range(15):
        w = width(k)
        chunk = raw[at:at + w * n]
        at += w * n
        b = bytearray(w * n)
        for i in range(w):
            b[i::w] = chunk[i * n:(i + 1) * n]
        cols.append(array.array("I" if k < INTS else "d" if k in POS else "f", bytes(b)))
    os.makedirs(run, exist_ok=True)
    out = [HEADER]
    for r in range(n):
        out.append(",".join(str(cols[k][r]) if k < INTS
                            else rust_shortest(cols[k][r]) if k in POS
                            else blaze_float(cols[k][r]) for k in range(15)))
    # stats.csv first, final.csv last and whole: a final.csv there means a
    # complete checkpoint.
    shutil.copy(os.path.join(src, "stats.csv"), os.path.join(run, "stats.csv"))
    tmp = os.path.join(run, "final.csv.part")
    with open(tmp, "w") as f:
        f.write("\n".join(out) + "\n")
    os.replace(tmp, os.path.join(run, "final.csv"))
    print(f"{run}/final.csv: {n} particles")


if __name__ == "__main__":
    a = sys.argv[1:]
    if len(a) in (3, 4) and a[0] == "pack":
        pack(a[1], a[2], int(a[3]) if len(a) == 4 else 15)
    elif len(a) == 3 and a[0] == "unpack":
        unpack(a[1], a[2])
    else:
        fail(__doc__.strip().splitlines()[-2].strip() + " | unpack PACK_DIR RUN_DIR")
