//! Convex shapes: the convex hull of a point set, the built-in shapes, and
//! their exact mass properties in the principal body frame.
//!
//! The hull is found by testing every plane through three points (fine for
//! the few dozen points a particle shape has; inputs are capped at
//! [`MAX_HULL_INPUT`]). Coplanar triangles merge into one face.

use blaze_kernels::mass::{mass_properties, symmetric_eigen, MassProperties};

/// Most input points the hull accepts.
pub const MAX_HULL_INPUT: usize = 256;
/// Most vertices and faces of a particle shape (the paper caps both at 16).
pub const MAX_VERTICES: usize = 32;
pub const MAX_FACES: usize = 32;
/// Range of the points' largest distance from the origin: the hull's
/// tolerances square it and its volume cubes it, which must stay finite
/// and non-zero in f64.
pub const MIN_HULL_SCALE: f64 = 1e-90;
pub const MAX_HULL_SCALE: f64 = 1e90;

/// A face: outward unit normal, plane offset (`normal . x = offset` on the
/// face), and its vertices counter-clockwise seen from outside.
#[derive(Clone, Debug, PartialEq)]
pub struct Face {
    pub normal: [f64; 3],
    pub offset: f64,
    pub vertices: Vec<usize>,
}

/// A convex polyhedron.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvexHull {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<Face>,
    pub edges: Vec<[usize; 2]>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HullError {
    #[error("{0} points: a solid needs at least 4")]
    TooFewPoints(usize),
    #[error("{0} points: the hull takes at most {MAX_HULL_INPUT}")]
    TooManyPoints(usize),
    #[error("the points lie up to {0:e} m from the origin; the hull works with squares and cubes of that, so it must lie within [{MIN_HULL_SCALE:e}, {MAX_HULL_SCALE:e}] m")]
    Scale(f64),
    #[error("the points are coplanar (or nearly): no solid")]
    Degenerate,
    #[error("the hull has {faces} faces and {vertices} vertices; the cap is {MAX_FACES} faces and {MAX_VERTICES} vertices")]
    OverCap { faces: usize, vertices: usize },
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

impl ConvexHull {
    /// The convex hull of `points`.
    pub fn from_points(points: &[[f64; 3]]) -> Result<Self, HullError> {
        let n = points.len();
        if n < 4 {
            return Err(HullError::TooFewPoints(n));
        }
        if n > MAX_HULL_INPUT {
            return Err(HullError::TooManyPoints(n));
        }
        // The largest coordinate, whose square (the norm's) could overflow.
        let largest = points.iter().flatten().map(|c| c.abs()).fold(0.0, f64::max);
        if !(MIN_HULL_SCALE..=MAX_HULL_SCALE).contains(&largest) {
            return Err(HullError::Scale(largest));
        }
        let scale = points.iter().map(|p| norm(*p)).fold(0.0, f64::max);
        let eps = 1e-9 * scale;
        let mut planes: Vec<([f64; 3], f64)> = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let nrm = cross(sub(points[j], points[i]), sub(points[k], points[i]));
                    let len = norm(nrm);
                    if len <= 1e-12 * scale * scale {
                        continue;
                    }
                    let mut nn = [nrm[0] / len, nrm[1] / len, nrm[2] / len];
                    let mut d = dot(nn, points[i]);
                    let (mut above, mut below) = (false, false);
                    for p in points {
                        let s = dot(nn, *p) - d;
                        above |= s > eps;
                        below |= s < -eps;
                    }
                    if above && below {
                        continue;
                    }
                    if above {
                        nn = [-nn[0], -nn[1], -nn[2]];
                        d = -d;
                    }
                    if !planes
                        .iter()
                        .any(|(m, e)| dot(*m, nn) > 1.0 - 1e-9 && (e - d).abs() <= eps)
                    {
                        planes.push((nn, d));
                    }
                }
            }
        }
        if planes.len() < 4 {
            return Err(HullError::Degenerate);
        }
        // Hull vertices: input points on at least three face planes.
        let on = |p: [f64; 3], (m, e): ([f64; 3], f64)| (dot(m, p) - e).abs() <= eps;
        let mut vertices: Vec<[f64; 3]> = Vec::new();
        for p in points {
            if planes.iter().filter(|pl| on(*p, **pl)).count() >= 3
                && !vertices.iter().any(|q| norm(sub(*q, *p)) <= eps)
            {
                vertices.push(*p);
            }
        }
        let mut faces = Vec::new();
        for &(m, e) in &planes {
            let mut vs: Vec<usize> = (0..vertices.len())
                .filter(|&v| on(vertices[v], (m, e)))
                .collect();
            // A plane through points the tolerance merged away holds too
            // few vertices to be a face.
            if vs.len() < 3 {
                return Err(HullError::Degenerate);
            }
            let c = vs.iter().fold([0.0; 3], |acc, &v| {
                [
                    acc[0] + vertices[v][0],
                    acc[1] + vertices[v][1],
                    acc[2] + vertices[v][2],
                ]
            });
            let c = [
                c[0] / vs.len() as f64,
                c[1] / vs.len() as f64,
                c[2] / vs.len() as f64,
            ];
            let u = {
                let d = sub(vertices[vs[0]], c);
                let l = norm(d);
                [d[0] / l, d[1] / l, d[2] / l]
            };
            let w = cross(m, u);
            vs.sort_by(|&a, &b| {
                let (da, db) = (sub(vertices[a], c), sub(vertices[b], c));
                let ta = dot(da, w).atan2(dot(da, u));
                let tb = dot(db, w).atan2(dot(db, u));
                ta.partial_cmp(&tb).unwrap_or(std::cmp::Ordering::Equal)
            });
            faces.push(Face {
                normal: m,
                offset: e,
                vertices: vs,
            });
        }
        let mut edges: Vec<[usize; 2]> = Vec::new();
        for f in &faces {
            for k in 0..f.vertices.len() {
                let (a, b) = (f.vertices[k], f.vertices[(k + 1) % f.vertices.len()]);
                let e = [a.min(b), a.max(b)];
                if !edges.contains(&e) {
                    edges.push(e);
                }
            }
        }
        if faces.len() > MAX_FACES || vertices.len() > MAX_VERTICES {
            return Err(HullError::OverCap {
                faces: faces.len(),
                vertices: vertices.len(),
            });
        }
        Ok(ConvexHull {
            vertices,
            faces,
            edges,
        })
    }

    /// Triangles of the surface, outward counter-clockwise (a fan per face).
    pub fn triangles(&self) -> impl Iterator<Item = [[f64; 3]; 3]> + '_ {
        self.faces.iter().flat_map(move |f| {
            (1..f.vertices.len() - 1).map(move |k| {
                [
                    self.vertices[f.vertices[0]],
                    self.vertices[f.vertices[k]],
                    self.vertices[f.vertices[k + 1]],
                ]
            })
        })
    }

    /// Volume, centroid and inertia at unit density.
    pub fn mass_properties(&self) -> MassProperties {
        mass_properties(self.triangles())
    }

    /// The same shape moved to its principal frame: centroid at the origin,
    /// axes along the inertia's eigenvectors. Returns it with the principal
    /// moments at unit density.
    pub fn to_principal_frame(&self) -> (ConvexHull, [f64; 3]) {
        let (h, m, _) = self.to_principal_frame_with_rotation();
        (h, m)
    }

    /// [`ConvexHull::to_principal_frame`], and the rotation (w, x, y, z)
    /// taking principal-frame directions to the shape's own frame.
    pub fn to_principal_frame_with_rotation(&self) -> (ConvexHull, [f64; 3], [f64; 4]) {
        let mp = self.mass_properties();
        let (moments, r) = symmetric_eigen(mp.inertia);
        // Body coordinates: R^T (x - c).
        let to_body = |p: [f64; 3]| {
            let d = sub(p, mp.centroid);
            [0, 1, 2].map(|col| r[0][col] * d[0] + r[1][col] * d[1] + r[2][col] * d[2])
        };
        let rot = |v: [f64; 3]| {
            [0, 1, 2].map(|col| r[0][col] * v[0] + r[1][col] * v[1] + r[2][col] * v[2])
        };
        let vertices: Vec<[f64; 3]> = self.vertices.iter().map(|p| to_body(*p)).collect();
        let faces = self
            .faces
            .iter()
            .map(|f| {
                let normal = rot(f.normal);
                let offset = dot(normal, vertices[f.vertices[0]]);
                Face {
                    normal,
                    offset,
                    vertices: f.vertices.clone(),
                }
            })
            .collect();
        // Columns of r are the principal axes in the shape's own frame.
        let m = glam::DMat3::from_cols_array_2d(&[
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ]);
        let q = glam::DQuat::from_mat3(&m).normalize();
        (
            ConvexHull {
                vertices,
                faces,
                edges: self.edges.clone(),
            },
            moments,
            [q.w, q.x, q.y, q.z],
        )
    }

    /// Radius of the smallest origin-centred sphere holding every vertex.
    pub fn bounding_radius(&self) -> f64 {
        self.vertices.iter().map(|v| norm(*v)).fold(0.0, f64::max)
    }
}

/// Vertices of the built-in shapes, scaled so the bounding radius is 1
/// unless said otherwise.
pub mod builtin {
    /// Axis-aligned box with half-extents (a, b, c).
    pub fn cuboid(a: f64, b: f64, c: f64) -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    v.push([sx * a, sy * b, sz * c]);
                }
            }
        }
        v
    }

    /// Regular tetrahedron with edge `a`.
    pub fn tetrahedron(a: f64) -> Vec<[f64; 3]> {
        let s = a / (2.0 * 2f64.sqrt());
        vec![[s, s, s], [s, -s, -s], [-s, s, -s], [-s, -s, s]]
    }

    /// Regular octahedron with edge `a`.
    pub fn octahedron(a: f64) -> Vec<[f64; 3]> {
        let r = a / 2f64.sqrt();
        vec![
            [r, 0.0, 0.0],
            [-r, 0.0, 0.0],
            [0.0, r, 0.0],
            [0.0, -r, 0.0],
            [0.0, 0.0, r],
            [0.0, 0.0, -r],
        ]
    }

    /// Regular icosahedron with circumradius 1.
    pub fn icosahedron() -> Vec<[f64; 3]> {
        let p = (1.0 + 5f64.sqrt()) / 2.0;
        let s = 1.0 / (1.0 + p * p).sqrt();
        let mut v = Vec::new();
        for a in [-1.0, 1.0] {
            for b in [-1.0, 1.0] {
                v.push([0.0, a * s, b * p * s]);
                v.push([a * s, b * p * s, 0.0]);
                v.push([b * p * s, 0.0, a * s]);
            }
        }
        v
    }

    /// Names of the shapes [`by_name`] knows.
    pub const NAMES: [&str; 7] = [
        "cube",
        "tetrahedron",
        "octahedron",
        "dodecahedron",
        "icosahedron",
        "hexagonal_prism",
        "corn",
    ];

    /// A built-in shape with circumradius 1 about its centroid (the corn
    /// kernel: about its vertex centre; it is rescaled to its bounding
    /// radius on load).
    pub fn by_name(name: &str) -> Option<Vec<[f64; 3]>> {
        let s3 = 3f64.sqrt();
        Some(match name {
            "cube" => cuboid(1.0 / s3, 1.0 / s3, 1.0 / s3),
            "tetrahedron" => tetrahedron(4.0 / 6f64.sqrt()),
            "octahedron" => octahedron(2f64.sqrt()),
            "dodecahedron" => dodecahedron(),
            "icosahedron" => icosahedron(),
            "hexagonal_prism" => hexagonal_prism(),
            "corn" => corn(),
            "pebble16" => pebble(10),
            "pebble32" => pebble(18),
            _ => return None,
        })
    }

    /// The 8-face polyhedron of the paper's scaling test, read as a
    /// hexagonal prism as tall as it is wide across corners (6 side faces,
    /// 2 caps, 12 vertices), circumradius 1.
    pub fn hexagonal_prism() -> Vec<[f64; 3]> {
        let rho = 1.0 / 2f64.sqrt();
        let mut v = Vec::new();
        for k in 0..6 {
            let t = k as f64 * std::f64::consts::PI / 3.0;
            for z in [-rho, rho] {
                v.push([rho * t.cos(), rho * t.sin(), z]);
            }
        }
        v
    }

    /// A rounded stone: the hull of `n` points spread evenly over the unit
    /// sphere (a Fibonacci lattice), all faces triangles: 2n - 4 faces,
    /// 3n - 6 edges. `pebble16` is 10 points, `pebble32` 18 (the benchmarks'
    /// 16- and 32-face shapes).
    pub fn pebble(n: usize) -> Vec<[f64; 3]> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|k| {
                let z = 1.0 - (2.0 * k as f64 + 1.0) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let t = golden * k as f64;
                [r * t.cos(), r * t.sin(), z]
            })
            .collect()
    }

    /// An elongated, flattened, tapered corn kernel: a frustum from a broad
    /// crown (1 x 0.6) to a narrow tip (0.4 x 0.24), 1 long along z; about
    /// circumradius 1 before rescaling.
    pub fn corn() -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for (hx, hy, z) in [(0.5f64, 0.3f64, 0.5f64), (0.2, 0.12, -0.5)] {
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    v.push([sx * hx, sy * hy, z]);
                }
            }
        }
        let r = v
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
            .fold(0.0, f64::max);
        v.into_iter().map(|p| p.map(|c| c / r)).collect()
    }

    /// Regular dodecahedron with circumradius 1.
    pub fn dodecahedron() -> Vec<[f64; 3]> {
        let p = (1.0 + 5f64.sqrt()) / 2.0;
        let s = 1.0 / 3f64.sqrt();
        let mut v = Vec::new();
        for a in [-1.0, 1.0] {
            for b in [-1.0, 1.0] {
                for c in [-1.0, 1.0] {
                    v.push([a * s, b * s, c * s]);
                }
                v.push([0.0, a * s / p, b * s * p]);
                v.push([a * s / p, b * s * p, 0.0]);
                v.push([b * s * p, 0.0, a * s / p]);
            }
        }
        v
    }
}

impl ConvexHull {
    /// The edges in the kernels' order: each with its two faces (`None`
    /// for an edge that does not border exactly two) and its
    /// [`ConvexShape::edge_turn`](blaze_kernels::shape::ConvexShape::edge_turn),
    /// parallel edges in runs. An edge's direction on the Gauss map is its
    /// second face's normal crossed with its first's; two are parallel when
    /// the sine between them is below 1e-9 (exact symmetry, in f64).
    pub fn edge_runs(&self) -> Vec<([usize; 2], Option<[usize; 2]>, u8)> {
        use blaze_kernels::shape::{EDGE_OPPOSITE, EDGE_OWN, EDGE_SAME};
        let with_faces: Vec<([usize; 2], Option<[usize; 2]>)> = self
            .edges
            .iter()
            .map(|e| {
                let mut faces = self
                    .faces
                    .iter()
                    .enumerate()
                    .filter(|(_, f)| f.vertices.contains(&e[0]) && f.vertices.contains(&e[1]))
                    .map(|(i, _)| i);
                let pair = match (faces.next(), faces.next(), faces.next()) {
                    (Some(a), Some(b), None) => Some([a, b]),
                    _ => None,
                };
                (*e, pair)
            })
            .collect();
        let gauss = |faces: Option<[usize; 2]>| {
            faces.map(|[a, b]| cross(self.faces[b].normal, self.faces[a].normal))
        };
        let mut runs: Vec<([usize; 2], Option<[usize; 2]>, u8)> = Vec::new();
        let mut placed = vec![false; with_faces.len()];
        for k in 0..with_faces.len() {
            if placed[k] {
                continue;
            }
            placed[k] = true;
            runs.push((with_faces[k].0, with_faces[k].1, EDGE_OWN));
            let Some(g) = gauss(with_faces[k].1) else {
                continue;
            };
            for m in k + 1..with_faces.len() {
                let Some(h) = gauss(with_faces[m].1) else {
                    continue;
                };
                if placed[m] || norm(cross(g, h)) > 1e-9 * norm(g) * norm(h) {
                    continue;
                }
                placed[m] = true;
                let turn = if dot(g, h) > 0.0 {
                    EDGE_SAME
                } else {
                    EDGE_OPPOSITE
                };
                runs.push((with_faces[m].0, with_faces[m].1, turn));
            }
        }
        runs
    }

    /// The kernels' table entry: vertices, faces, face vertex order, edges
    /// with their two faces, bounding radius. The hull must already be in
    /// its body frame (see [`ConvexHull::to_principal_frame`]).
    pub fn to_kernel<R: blaze_kernels::Scalar>(&self) -> blaze_kernels::shape::ConvexShape<R> {
        use blaze_kernels::shape::{
            ConvexShape, EDGE_OWN, MAX_EDGES, MAX_FACES, MAX_FACE_SLOTS, MAX_VERTICES,
        };
        use blaze_kernels::{Vector3, V3};
        let v3 = |a: [f64; 3]| V3::<R>::new(R::lit(a[0]), R::lit(a[1]), R::lit(a[2]));
        let mut s = ConvexShape::<R> {
            n_vertices: self.vertices.len() as u32,
            n_faces: self.faces.len() as u32,
            n_edges: self.edges.len() as u32,
            n_edge_runs: 0,
            bound_radius: R::lit(self.bounding_radius()),
            vertices: [V3::<R>::ZERO; MAX_VERTICES],
            normals: [V3::<R>::ZERO; MAX_FACES],
            offsets: [R::ZERO; MAX_FACES],
            face_edges: [[0; 2]; MAX_FACES],
            edge_gauss: [[V3::<R>::ZERO; 3]; MAX_EDGES],
            edges: [[0; 2]; MAX_EDGES],
            edge_faces: [[0; 2]; MAX_EDGES],
            edge_turn: [EDGE_OWN; MAX_EDGES],
            face_first: [0; MAX_FACES],
            face_len: [0; MAX_FACES],
            face_slots: [0; MAX_FACE_SLOTS],
        };
        for (k, v) in self.vertices.iter().enumerate().take(MAX_VERTICES) {
            s.vertices[k] = v3(*v);
        }
        let mut slot = 0usize;
        for (k, f) in self.faces.iter().enumerate().take(MAX_FACES) {
            s.normals[k] = v3(f.normal);
            s.offsets[k] = R::lit(f.offset);
            s.face_first[k] = slot as u8;
            s.face_len[k] = f.vertices.len() as u8;
            for &v in &f.vertices {
                if slot < MAX_FACE_SLOTS {
                    s.face_slots[slot] = v as u8;
                    slot += 1;
                }
            }
        }
        for (k, (e, faces, turn)) in self.edge_runs().into_iter().enumerate().take(MAX_EDGES) {
            s.edges[k] = [e[0] as u8, e[1] as u8];
            s.edge_turn[k] = turn;
            s.n_edge_runs += (turn == EDGE_OWN) as u32;
            if let Some([fa, fb]) = faces {
                let (na, nb) = (s.normals[fa], s.normals[fb]);
                s.edge_gauss[k] = [na, nb, nb.cross(na)];
                s.edge_faces[k] = [fa as u8, fb as u8];
                for f in [fa, fb] {
                    s.face_edges[f][k / 32] |= 1 << (k % 32);
                }
            }
        }
        s
    }
}
