//! Triangle-mesh walls: checking a mesh (degenerate triangles, edges shared
//! by more than two triangles), deciding which triangle owns each shared
//! edge and vertex, generating hoppers, and the walls' own grid, in which
//! each cell lists the triangles a particle centred in it can touch.

use std::collections::HashMap;

use blaze_kernels::params::{
    GridParams, Triangle, TRI_EDGE_ABOVE0, TRI_EDGE_BELOW0, TRI_EDGE_FLAT0, TRI_ENABLED,
    TRI_OWNS_EDGE0, TRI_OWNS_VERTEX0,
};
use blaze_kernels::Scalar;

use blaze_kernels::math::v3;

/// Vertices closer than this fraction of the mesh's size are one vertex.
pub const WELD_TOLERANCE: f64 = 1e-9;
/// A neighbour whose far vertex lies within this fraction of the shared
/// edge's length of a triangle's plane continues that plane.
pub const FLAT_TOLERANCE: f64 = 1e-6;
/// A triangle with an area below this fraction of the mesh's size squared is
/// degenerate.
pub const AREA_TOLERANCE: f64 = 1e-12;
/// Most cells of the wall grid along one axis.
const MAX_CELLS_PER_AXIS: f64 = 256.0;

/// One mesh wall as a scene gives it.
#[derive(Clone, Debug)]
pub struct MeshWall {
    pub name: String,
    pub material: usize,
    /// Row of the wall-parameter table.
    pub wall_index: usize,
    pub triangles: Vec<[[f64; 3]; 3]>,
    /// Ownership flags (see [`Triangle::flags`]), enabled bit included.
    pub flags: Vec<u32>,
    /// A gate: the wall disappears at this time (s).
    pub opens_at: Option<f64>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Checks a mesh and returns each triangle's flags: a triangle owns an edge
/// or vertex when it is the first triangle to use it, and each edge is
/// marked by how its neighbour meets it (`TRI_EDGE_*`; edges are matched by
/// their welded end points, so a T-junction counts as a boundary). The
/// error names the triangle.
pub fn check_mesh(tris: &[[[f64; 3]; 3]]) -> Result<Vec<u32>, String> {
    let (lo, hi) = bounds(tris.iter().flatten());
    let size = norm(sub(hi, lo)).max(f64::MIN_POSITIVE);
    let q = |p: [f64; 3]| p.map(|c| (c / (size * WELD_TOLERANCE)).round() as i64);
    let mut vertex_ids: HashMap<[i64; 3], u32> = HashMap::new();
    let mut edge_users: HashMap<(u32, u32), Vec<(usize, usize)>> = HashMap::new();
    let mut flags = Vec::with_capacity(tris.len());
    for (k, t) in tris.iter().enumerate() {
        let area = 0.5 * norm(cross(sub(t[1], t[0]), sub(t[2], t[0])));
        if !(area > AREA_TOLERANCE * size * size) {
            return Err(format!(
                "triangle {k} {t:?} is degenerate (area {area:.3e})"
            ));
        }
        let mut f = TRI_ENABLED;
        let mut ids = [0u32; 3];
        for (v, p) in t.iter().enumerate() {
            let next = vertex_ids.len() as u32;
            let id = *vertex_ids.entry(q(*p)).or_insert_with(|| {
                f |= TRI_OWNS_VERTEX0 << v;
                next
            });
            ids[v] = id;
        }
        if ids[0] == ids[1] || ids[1] == ids[2] || ids[0] == ids[2] {
            return Err(format!(
                "triangle {k} {t:?} has two vertices closer than the weld tolerance"
            ));
        }
        for e in 0..3 {
            let (a, b) = (ids[e], ids[(e + 1) % 3]);
            let users = edge_users.entry((a.min(b), a.max(b))).or_default();
            users.push((k, e));
            if users.len() == 1 {
                f |= TRI_OWNS_EDGE0 << e;
            } else if users.len() > 2 {
                return Err(format!(
                    "triangle {k}: its edge {:?}-{:?} is shared by more than two triangles (the mesh is not manifold)",
                    t[e],
                    t[(e + 1) % 3]
                ));
            }
        }
        flags.push(f);
    }
    for users in edge_users.values() {
        for &(k, e) in users {
            for &(j, _) in users.iter().filter(|u| u.0 != k) {
                flags[k] |= crease(&tris[k], e, &tris[j]) << e;
            }
        }
    }
    Ok(flags)
}

/// How triangle `u`, sharing edge `e` of `t`, meets `t`: the side of `t`'s
/// plane its far vertex lies on (`TRI_EDGE_*0`, to be shifted by `e`).
fn crease(t: &[[f64; 3]; 3], e: usize, u: &[[f64; 3]; 3]) -> u32 {
    let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
    let n = n.map(|x| x / norm(n));
    let (p, q) = (t[e], t[(e + 1) % 3]);
    let len = norm(sub(q, p));
    // The far vertex: the one farthest from the shared edge's ends.
    let far = u
        .iter()
        .copied()
        .max_by(|a, b| {
            let d = |v: [f64; 3]| norm(sub(v, p)).min(norm(sub(v, q)));
            d(*a).total_cmp(&d(*b))
        })
        .unwrap_or(p);
    let d = sub(far, p);
    let h = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
    if h.abs() <= FLAT_TOLERANCE * len {
        TRI_EDGE_FLAT0
    } else if h > 0.0 {
        TRI_EDGE_ABOVE0
    } else {
        TRI_EDGE_BELOW0
    }
}

fn bounds<'a>(pts: impl Iterator<Item = &'a [f64; 3]>) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// A hopper's geometry (see docs/scene-format.md, `kind = "hopper"`).
#[derive(Clone, Copy, Debug)]
pub struct HopperSpec {
    /// Centre of the outlet (m).
    pub outlet_centre: [f64; 3],
    /// Inner width of the bin in x and y (m).
    pub bin: [f64; 2],
    /// Outlet size in x and y (m), centred.
    pub outlet: [f64; 2],
    /// Height of the vertical walls (m), above the converging section.
    pub height: f64,
    /// Height of the converging section (m); 0 for a flat bottom.
    pub converging_height: f64,
    /// Tilt of a flat bottom about the y axis (degrees; +: rising to +x).
    pub bottom_angle_deg: f64,
}

/// Two triangles of the quad a-b-c-d (in order round it).
fn quad(out: &mut Vec<[[f64; 3]; 3]>, a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) {
    out.push([a, b, c]);
    out.push([a, c, d]);
}

/// A triangle by its corners.
pub type Tri = [[f64; 3]; 3];

/// The hopper's walls and the gate over its outlet, as triangles.
pub fn hopper_triangles(h: &HopperSpec) -> (Vec<Tri>, Vec<Tri>) {
    let [cx, cy, cz] = h.outlet_centre;
    let (bx, by) = (h.bin[0] / 2.0, h.bin[1] / 2.0);
    let (ox, oy) = (h.outlet[0] / 2.0, h.outlet[1] / 2.0);
    let slope = h.bottom_angle_deg.to_radians().tan();
    // Height of the bottom (or the outlet plane) at x.
    let zb = |x: f64| cz + slope * (x - cx);
    let p = |x: f64, y: f64, z: f64| [cx + x, cy + y, z];
    let mut walls = Vec::new();
    let mut gate = Vec::new();
    let outlet = [
        p(-ox, -oy, zb(cx - ox)),
        p(ox, -oy, zb(cx + ox)),
        p(ox, oy, zb(cx + ox)),
        p(-ox, oy, zb(cx - ox)),
    ];
    quad(&mut gate, outlet[0], outlet[1], outlet[2], outlet[3]);
    let (base_z, top) = if h.converging_height > 0.0 {
        // Four sloped faces from the outlet's rim to the bin's.
        let zt = cz + h.converging_height;
        let rim = [
            p(-bx, -by, zt),
            p(bx, -by, zt),
            p(bx, by, zt),
            p(-bx, by, zt),
        ];
        for k in 0..4 {
            let j = (k + 1) % 4;
            quad(&mut walls, outlet[k], outlet[j], rim[j], rim[k]);
        }
        (None, zt + h.height)
    } else {
        // A flat bottom round the outlet: the eight cells of a 3 x 3 grid
        // round it, so that every edge is shared whole (no T-junction).
        let xs = [-bx, -ox, ox, bx];
        let ys = [-by, -oy, oy, by];
        for i in 0..3 {
            for j in 0..3 {
                let (x0, x1, y0, y1) = (xs[i], xs[i + 1], ys[j], ys[j + 1]);
                if (i, j) == (1, 1) || !(x1 - x0 > 0.0 && y1 - y0 > 0.0) {
                    continue;
                }
                quad(
                    &mut walls,
                    p(x0, y0, zb(cx + x0)),
                    p(x1, y0, zb(cx + x1)),
                    p(x1, y1, zb(cx + x1)),
                    p(x0, y1, zb(cx + x0)),
                );
            }
        }
        (Some(()), cz + h.height.max(0.0) + slope.abs() * bx)
    };
    // Vertical walls, from the bottom (or the converging section's rim) up;
    // over a flat bottom each is cut where the bottom's grid meets it.
    let zlow = |x: f64| {
        if base_z.is_some() {
            zb(cx + x)
        } else {
            cz + h.converging_height
        }
    };
    let corners = [(-bx, -by), (bx, -by), (bx, by), (-bx, by)];
    for k in 0..4 {
        let (x0, y0) = corners[k];
        let (x1, y1) = corners[(k + 1) % 4];
        let cuts: &[f64] = match (base_z.is_some(), k % 2) {
            (false, _) => &[0.0, 1.0],
            // Along x: cut at -ox and ox (as fractions of the way).
            (true, 0) => &[0.0, (bx - ox) / (2.0 * bx), (bx + ox) / (2.0 * bx), 1.0],
            (true, _) => &[0.0, (by - oy) / (2.0 * by), (by + oy) / (2.0 * by), 1.0],
        };
        for w in cuts.windows(2) {
            let at = |f: f64| (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
            let ((xa, ya), (xb, yb)) = (at(w[0]), at(w[1]));
            if w[1] - w[0] <= 0.0 {
                continue;
            }
            quad(
                &mut walls,
                p(xa, ya, zlow(xa)),
                p(xb, yb, zlow(xb)),
                p(xb, yb, top),
                p(xa, ya, top),
            );
        }
    }
    (walls, gate)
}

/// The mesh walls of a model, ready for the kernels: triangles, their grid,
/// and the gates.
#[derive(Clone, Debug)]
pub struct MeshGrid {
    pub triangles: Vec<Triangle<f64>>,
    pub grid: GridParams<f64>,
    /// Offsets into `items`, one per cell and one past the last.
    pub cells: Vec<u32>,
    pub items: Vec<u32>,
    /// (opening time, triangle range) of each gate.
    pub gates: Vec<(f64, std::ops::Range<usize>)>,
}

/// How far, in bounding radii, the mesh grid lists a triangle from a
/// sphere's centre: a near contact is missed only by a sphere that moves
/// more than half its radius in a step, a step at which no contact could
/// be resolved at all.
pub const NEAR_REACH: f64 = 1.25;

impl MeshGrid {
    /// Builds the grid over every mesh wall; `radius` is the largest
    /// bounding radius of any particle type. A cell lists the triangles
    /// within [`NEAR_REACH`] radii of it, so that a sphere's near contact
    /// (a gap under half of what it moves in a step,
    /// [`window`](blaze_kernels::force_law::window)) is found as on a plane.
    pub fn build(meshes: &[MeshWall], radius: f64) -> MeshGrid {
        let reach = NEAR_REACH * radius;
        let mut triangles = Vec::new();
        let mut gates = Vec::new();
        for m in meshes {
            let start = triangles.len();
            for (t, f) in m.triangles.iter().zip(&m.flags) {
                let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
                let l = norm(n);
                triangles.push(Triangle {
                    a: v3::<f64>(t[0]),
                    b: v3::<f64>(t[1]),
                    c: v3::<f64>(t[2]),
                    normal: v3::<f64>(n.map(|x| x / l)),
                    wall: m.wall_index as u32,
                    flags: *f,
                });
            }
            if let Some(at) = m.opens_at {
                gates.push((at, start..triangles.len()));
            }
        }
        if triangles.is_empty() {
            return MeshGrid {
                triangles,
                grid: GridParams {
                    origin: v3::<f64>([0.0; 3]),
                    cell_size: 1.0,
                    inv_cell_size: 1.0,
                    dims: [0; 3],
                    _pad: 0,
                },
                cells: vec![0],
                items: vec![],
                gates,
            };
        }
        let (lo, hi) = bounds(meshes.iter().flat_map(|m| m.triangles.iter().flatten()));
        let lo = lo.map(|c| c - reach);
        let hi = hi.map(|c| c + reach);
        let extent = sub(hi, lo);
        let longest = extent.iter().cloned().fold(0.0, f64::max);
        let cell = (2.0 * reach)
            .max(longest / MAX_CELLS_PER_AXIS)
            .max(f64::MIN_POSITIVE);
        let dims = extent.map(|e| ((e / cell).ceil() as u32).max(1));
        let n_cells = dims.iter().map(|&d| d as usize).product::<usize>();
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n_cells];
        let half_diag = 0.5 * cell * 3f64.sqrt();
        for (k, t) in triangles.iter().enumerate() {
            let vs = [t.a, t.b, t.c].map(|v| [v.x, v.y, v.z]);
            let (tlo, thi) = bounds(vs.iter());
            let c0 = [0, 1, 2].map(|a| {
                (((tlo[a] - reach - lo[a]) / cell).floor().max(0.0) as u32).min(dims[a] - 1)
            });
            let c1 = [0, 1, 2].map(|a| {
                (((thi[a] + reach - lo[a]) / cell).floor().max(0.0) as u32).min(dims[a] - 1)
            });
            let n = [t.normal.x, t.normal.y, t.normal.z];
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        let centre = [x, y, z].map(|c| c as f64 + 0.5);
                        let centre = [0, 1, 2].map(|a| lo[a] + centre[a] * cell);
                        // Only cells near the triangle's plane.
                        let d = sub(centre, vs[0]);
                        if (d[0] * n[0] + d[1] * n[1] + d[2] * n[2]).abs() > reach + half_diag {
                            continue;
                        }
                        let key = x as usize
                            + dims[0] as usize * (y as usize + dims[1] as usize * z as usize);
                        lists[key].push(k as u32);
                    }
                }
            }
        }
        let mut cells = Vec::with_capacity(n_cells + 1);
        let mut items = Vec::new();
        for l in &lists {
            cells.push(items.len() as u32);
            items.extend_from_slice(l);
        }
        cells.push(items.len() as u32);
        MeshGrid {
            triangles,
            grid: GridParams {
                origin: v3::<f64>(lo),
                cell_size: cell,
                inv_cell_size: 1.0 / cell,
                dims,
                _pad: 0,
            },
            cells,
            items,
            gates,
        }
    }

    /// Opens the gates due by `time`: clears their triangles' enabled bit.
    /// Returns whether anything changed.
    pub fn open_gates(&mut self, time: f64) -> bool {
        let mut changed = false;
        for (at, range) in &self.gates {
            if time >= *at {
                for t in &mut self.triangles[range.clone()] {
                    if t.flags & TRI_ENABLED != 0 {
                        t.flags &= !TRI_ENABLED;
                        changed = true;
                    }
                }
            }
        }
        changed
    }

    /// The triangles in precision `R`.
    pub fn triangles_as<R: Scalar>(&self) -> Vec<Triangle<R>> {
        self.triangles
            .iter()
            .map(|t| Triangle {
                a: conv::<R>(t.a),
                b: conv::<R>(t.b),
                c: conv::<R>(t.c),
                normal: conv::<R>(t.normal),
                wall: t.wall,
                flags: t.flags,
            })
            .collect()
    }

    pub fn grid_as<R: Scalar>(&self) -> GridParams<R> {
        let g = &self.grid;
        GridParams {
            origin: conv::<R>(g.origin),
            cell_size: R::lit(g.cell_size),
            inv_cell_size: R::lit(g.inv_cell_size),
            dims: g.dims,
            _pad: 0,
        }
    }
}

fn conv<R: Scalar>(v: glam::DVec3) -> blaze_kernels::math::V3<R> {
    v3::<R>([v.x, v.y, v.z])
}
