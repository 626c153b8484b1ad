# beads.sh NX NY NZ: a sphere packing of NX*NY*NZ beads (r = 2 mm) falling
# into a box that fits it, as a scene on stdout.
nx=$1 ny=$2 nz=$3
w=$(python3 -c "print(round($nx*0.0045+0.002,4))"); d=$(python3 -c "print(round($ny*0.0045+0.002,4))"); h=$(python3 -c "print(round($nz*0.0045*1.6+0.01,4))")
cat <<TOML
[simulation]
name = "view-bench-$((nx*ny*nz))"
dt = "auto"
duration = 10.0
gravity = [0.0, 0.0, ${G:--9.81}]
[output]
stats_interval = 2000
frame_interval = 100000000
[[material]]
name = "glass"
[[contact]]
materials = ["glass", "glass"]
stiffness = 1.0e4
restitution = 0.5
friction = 0.3
[[particle_type]]
name = "bead"
shape = "sphere"
radius = 0.002
density = 2500.0
material = "glass"
[[wall]]
name = "bin"
kind = "box"
min = [0.0, 0.0, 0.0]
max = [$w, $d, $h]
material = "glass"
[[particles]]
type = "bead"
grid = { origin = [0.00325, 0.00325, 0.005], spacing = 0.0045, counts = [$nx, $ny, $nz], jitter = ${J:-0.1}, seed = 1 }
TOML
