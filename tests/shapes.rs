//! Convex hulls and exact mass properties against closed forms.

use blaze_host::scene::shapes::{builtin, ConvexHull, HullError};

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

fn diag(h: &ConvexHull) -> (f64, [f64; 3], [[f64; 3]; 3]) {
    let mp = h.mass_properties();
    (mp.volume, mp.centroid, mp.inertia)
}

#[test]
fn cube_and_box() {
    let (a, b, c) = (2.0, 3.0, 5.0);
    let h = ConvexHull::from_points(&builtin::cuboid(a / 2.0, b / 2.0, c / 2.0)).unwrap();
    assert_eq!((h.vertices.len(), h.faces.len(), h.edges.len()), (8, 6, 12));
    let (v, g, i) = diag(&h);
    assert!(close(v, a * b * c, 1e-12));
    assert!(g.iter().all(|x| x.abs() < 1e-12));
    let m = v;
    assert!(close(i[0][0], m * (b * b + c * c) / 12.0, 1e-12));
    assert!(close(i[1][1], m * (a * a + c * c) / 12.0, 1e-12));
    assert!(close(i[2][2], m * (a * a + b * b) / 12.0, 1e-12));
    assert!(i[0][1].abs() < 1e-12 && i[0][2].abs() < 1e-12 && i[1][2].abs() < 1e-12);
    // Each face has 4 vertices, counter-clockwise seen from outside.
    for f in &h.faces {
        assert_eq!(f.vertices.len(), 4);
        let p: Vec<[f64; 3]> = f.vertices.iter().map(|&k| h.vertices[k]).collect();
        let e1 = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
        let e2 = [p[2][0] - p[1][0], p[2][1] - p[1][1], p[2][2] - p[1][2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        assert!(n[0] * f.normal[0] + n[1] * f.normal[1] + n[2] * f.normal[2] > 0.0);
    }
}

#[test]
fn regular_tetrahedron() {
    let a = 1.5;
    let h = ConvexHull::from_points(&builtin::tetrahedron(a)).unwrap();
    assert_eq!((h.vertices.len(), h.faces.len(), h.edges.len()), (4, 4, 6));
    let (v, _, i) = diag(&h);
    assert!(close(v, a.powi(3) / (6.0 * 2f64.sqrt()), 1e-12));
    for k in 0..3 {
        assert!(close(i[k][k], v * a * a / 20.0, 1e-12), "{:?}", i);
    }
}

#[test]
fn regular_octahedron() {
    let a = 0.7;
    let h = ConvexHull::from_points(&builtin::octahedron(a)).unwrap();
    assert_eq!((h.vertices.len(), h.faces.len(), h.edges.len()), (6, 8, 12));
    let (v, _, i) = diag(&h);
    assert!(close(v, 2f64.sqrt() / 3.0 * a.powi(3), 1e-12));
    for (k, row) in i.iter().enumerate() {
        assert!(close(row[k], v * a * a / 10.0, 1e-12));
    }
}

#[test]
fn icosahedron_and_dodecahedron() {
    let s5 = 5f64.sqrt();
    let h = ConvexHull::from_points(&builtin::icosahedron()).unwrap();
    assert_eq!(
        (h.vertices.len(), h.faces.len(), h.edges.len()),
        (12, 20, 30)
    );
    let a = 4.0 / (10.0 + 2.0 * s5).sqrt();
    assert!(close(
        h.mass_properties().volume,
        5.0 / 12.0 * (3.0 + s5) * a.powi(3),
        1e-12
    ));
    let h = ConvexHull::from_points(&builtin::dodecahedron()).unwrap();
    assert_eq!(
        (h.vertices.len(), h.faces.len(), h.edges.len()),
        (20, 12, 30)
    );
    let a = 4.0 / (3f64.sqrt() * (1.0 + s5));
    assert!(close(
        h.mass_properties().volume,
        (15.0 + 7.0 * s5) / 4.0 * a.powi(3),
        1e-12
    ));
    assert!(close(h.bounding_radius(), 1.0, 1e-12));
}

#[test]
fn principal_frame_of_a_rotated_shifted_box() {
    let (a, b, c) = (1.0, 2.0, 4.0);
    // Rotate 30 degrees about (1, 1, 1)/sqrt(3) and shift by (5, -2, 7).
    let q = glam::DQuat::from_axis_angle(glam::DVec3::ONE.normalize(), 30f64.to_radians());
    let pts: Vec<[f64; 3]> = builtin::cuboid(a / 2.0, b / 2.0, c / 2.0)
        .into_iter()
        .map(|p| (q * glam::DVec3::from_array(p) + glam::DVec3::new(5.0, -2.0, 7.0)).to_array())
        .collect();
    let h = ConvexHull::from_points(&pts).unwrap();
    let (body, moments) = h.to_principal_frame();
    let m = a * b * c;
    let mut expected = [
        m * (b * b + c * c) / 12.0,
        m * (a * a + c * c) / 12.0,
        m * (a * a + b * b) / 12.0,
    ];
    expected.sort_by(|x, y| x.partial_cmp(y).unwrap());
    for k in 0..3 {
        assert!(
            close(moments[k], expected[k], 1e-10),
            "{moments:?} vs {expected:?}"
        );
    }
    let mp = body.mass_properties();
    assert!(mp.centroid.iter().all(|x| x.abs() < 1e-10));
    assert!(
        mp.inertia[0][1].abs() < 1e-10
            && mp.inertia[0][2].abs() < 1e-10
            && mp.inertia[1][2].abs() < 1e-10
    );
}

#[test]
fn degenerate_inputs_are_rejected() {
    assert_eq!(
        ConvexHull::from_points(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
        Err(HullError::TooFewPoints(3))
    );
    let flat = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.5, 0.2, 0.0],
    ];
    assert_eq!(ConvexHull::from_points(&flat), Err(HullError::Degenerate));
    // A 64-gon prism has 66 faces: over the cap.
    let mut prism = Vec::new();
    for k in 0..64 {
        let t = k as f64 / 64.0 * std::f64::consts::TAU;
        prism.push([t.cos(), t.sin(), 0.0]);
        prism.push([t.cos(), t.sin(), 1.0]);
    }
    assert!(matches!(
        ConvexHull::from_points(&prism),
        Err(HullError::OverCap { .. })
    ));
}

/// The benchmarks' 16- and 32-face pebbles: hulls of 10 and 18 points on
/// the unit sphere, every point a vertex and every face a triangle (Euler:
/// F = 2V - 4, E = 3V - 6), inside the unit sphere and touching it.
#[test]
fn pebbles_have_their_face_counts() {
    for (name, v) in [("pebble16", 10), ("pebble32", 18)] {
        let h = ConvexHull::from_points(&builtin::by_name(name).unwrap()).unwrap();
        assert_eq!(
            (h.vertices.len(), h.faces.len(), h.edges.len()),
            (v, 2 * v - 4, 3 * v - 6),
            "{name}"
        );
        assert!(
            close(h.bounding_radius(), 1.0, 1e-3),
            "{name}: {}",
            h.bounding_radius()
        );
        // A hull of points on a sphere holds less than the ball.
        let vol = h.mass_properties().volume;
        assert!(
            vol > 0.3 * 4.0 / 3.0 * std::f64::consts::PI && vol < 4.0 / 3.0 * std::f64::consts::PI,
            "{name}: {vol}"
        );
    }
}

/// The kernels' edge table keeps parallel edges in runs: every edge of the
/// hull once, each run's members parallel on the Gauss map to its first
/// edge with the stated sense, no two runs parallel, and the runs of the
/// symmetric shapes counted by hand (a hexagonal prism: its 6 side edges,
/// and 3 directions of 4 cap edges each).
#[test]
fn parallel_edges_are_stored_in_runs() {
    use blaze_kernels::shape::{EDGE_OPPOSITE, EDGE_OWN, EDGE_SAME};
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for (name, want) in [
        ("cube", 3),
        ("tetrahedron", 6),
        ("octahedron", 6),
        ("hexagonal_prism", 4),
        ("corn", 6),
        ("dodecahedron", 15),
        ("pebble16", 24),
        ("pebble32", 48),
    ] {
        let h = ConvexHull::from_points(&builtin::by_name(name).unwrap()).unwrap();
        let runs = h.edge_runs();
        let mut edges: Vec<[usize; 2]> = runs.iter().map(|r| r.0).collect();
        let mut hull_edges = h.edges.clone();
        edges.sort();
        hull_edges.sort();
        assert_eq!(edges, hull_edges, "{name}: not the hull's edges");
        let gauss = |faces: Option<[usize; 2]>| {
            let [a, b] = faces.unwrap();
            cross(h.faces[b].normal, h.faces[a].normal)
        };
        let mut firsts: Vec<[f64; 3]> = Vec::new();
        for r in &runs {
            let g = gauss(r.1);
            let sin =
                |u: [f64; 3]| dot(cross(u, g), cross(u, g)).sqrt() / (dot(u, u) * dot(g, g)).sqrt();
            match r.2 {
                EDGE_OWN => {
                    assert!(
                        firsts.iter().all(|&u| sin(u) > 1e-6),
                        "{name}: two runs parallel"
                    );
                    firsts.push(g);
                }
                turn => {
                    let u = *firsts.last().unwrap();
                    assert!(
                        sin(u) < 1e-12,
                        "{name}: a run's edge is not parallel to its first"
                    );
                    let want = if dot(u, g) > 0.0 {
                        EDGE_SAME
                    } else {
                        EDGE_OPPOSITE
                    };
                    assert_eq!(turn, want, "{name}: wrong sense");
                }
            }
        }
        assert_eq!(firsts.len(), want, "{name}: runs");
        let table = h.to_kernel::<f64>();
        assert_eq!(table.n_edge_runs as usize, want, "{name}: n_edge_runs");
        assert_eq!(table.edge_turn(0), EDGE_OWN);
    }
}
