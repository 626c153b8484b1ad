//! Polyhedron-polyhedron contact: exact cases with known normal, depth and
//! point, and a randomised cross-check against parry3d's contact query.

use blaze_host::scene::shapes::{builtin, ConvexHull};
use blaze_host::scene::SplitMix64;
use blaze_kernels::query::{contact_polyhedron_polyhedron, Pose};
use blaze_kernels::shape::ConvexShape;
use glam::{DQuat, DVec3};

fn shape(points: &[[f64; 3]]) -> (ConvexShape<f64>, ConvexHull) {
    let (h, _) = ConvexHull::from_points(points)
        .unwrap()
        .to_principal_frame();
    (h.to_kernel::<f64>(), h)
}

fn cube(half: f64) -> ConvexShape<f64> {
    // Axis-aligned and centred already: keep the frame as is.
    ConvexHull::from_points(&builtin::cuboid(half, half, half))
        .unwrap()
        .to_kernel()
}

fn cuboid(a: f64, b: f64, c: f64) -> ConvexShape<f64> {
    ConvexHull::from_points(&builtin::cuboid(a, b, c))
        .unwrap()
        .to_kernel()
}

fn pose(p: [f64; 3], q: DQuat) -> Pose<f64> {
    Pose {
        pos: DVec3::from_array(p),
        rot: q,
    }
}

#[allow(
    clippy::too_many_arguments,
    reason = "a case reads as its two bodies and the expected normal, depth and point"
)]
fn check(
    name: &str,
    s1: &ConvexShape<f64>,
    p1: Pose<f64>,
    s2: &ConvexShape<f64>,
    p2: Pose<f64>,
    n: [f64; 3],
    h: f64,
    point: [f64; 3],
) {
    let c = contact_polyhedron_polyhedron(s1, &p1, s2, &p2)
        .unwrap_or_else(|| panic!("{name}: no contact"));
    assert!(
        (c.normal12 - DVec3::from_array(n)).length() < 1e-9,
        "{name}: normal {:?}",
        c.normal12
    );
    assert!(
        (c.overlap - h).abs() < 1e-9,
        "{name}: depth {} instead of {h}",
        c.overlap
    );
    assert!(
        (c.point - DVec3::from_array(point)).length() < 1e-9,
        "{name}: point {:?}",
        c.point
    );
    // Swapping the bodies flips the normal and keeps depth and point.
    let d = contact_polyhedron_polyhedron(s2, &p2, s1, &p1).unwrap();
    assert!(
        (d.normal12 + c.normal12).length() < 1e-9 && (d.overlap - c.overlap).abs() < 1e-9,
        "{name}: not symmetric"
    );
    assert!(
        (d.point - c.point).length() < 1e-9,
        "{name}: point not symmetric {:?} {:?}",
        d.point,
        c.point
    );
}

const H: f64 = 0.01;

#[test]
fn face_face() {
    let c = cube(0.5);
    check(
        "face-face",
        &c,
        pose([0.0; 3], DQuat::IDENTITY),
        &c,
        pose([0.2, -0.1, 1.0 - H], DQuat::IDENTITY),
        [0.0, 0.0, 1.0],
        H,
        [0.1, -0.05, 0.5 - H / 2.0],
    );
}

#[test]
fn small_box_on_large() {
    let big = cuboid(2.0, 2.0, 0.5);
    let small = cube(0.25);
    check(
        "small-on-large",
        &big,
        pose([0.0; 3], DQuat::IDENTITY),
        &small,
        pose([0.7, -0.3, 0.75 - H], DQuat::IDENTITY),
        [0.0, 0.0, 1.0],
        H,
        [0.7, -0.3, 0.5 - H / 2.0],
    );
}

#[test]
fn edge_face() {
    let c = cube(0.5);
    let q = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_4);
    let z = 0.5 + 0.5 * 2f64.sqrt() - H;
    check(
        "edge-face",
        &c,
        pose([0.0; 3], DQuat::IDENTITY),
        &c,
        pose([0.0, 0.1, z], q),
        [0.0, 0.0, 1.0],
        H,
        [0.0, 0.1, 0.5 - H / 2.0],
    );
}

#[test]
fn vertex_face() {
    let c = cube(0.5);
    // Turn the body diagonal (1, 1, 1) to point straight down.
    let q = DQuat::from_rotation_arc(DVec3::ONE.normalize(), -DVec3::Z);
    let z = 0.5 + 0.5 * 3f64.sqrt() - H;
    check(
        "vertex-face",
        &c,
        pose([0.0; 3], DQuat::IDENTITY),
        &c,
        pose([0.1, 0.2, z], q),
        [0.0, 0.0, 1.0],
        H,
        [0.1, 0.2, 0.5 - H / 2.0],
    );
}

#[test]
fn edge_edge() {
    let c = cube(0.5);
    let s2 = 2f64.sqrt();
    // Lower cube: a top edge along y; upper cube: a bottom edge along x.
    let q1 = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_4);
    let q2 = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_4);
    check(
        "edge-edge",
        &c,
        pose([0.0; 3], q1),
        &c,
        pose([0.0, 0.0, s2 - H], q2),
        [0.0, 0.0, 1.0],
        H,
        [0.0, 0.0, 0.5 * s2 - H / 2.0],
    );
}

#[test]
fn separated_bodies_do_not_touch() {
    let c = cube(0.5);
    assert!(contact_polyhedron_polyhedron(
        &c,
        &pose([0.0; 3], DQuat::IDENTITY),
        &c,
        &pose([0.0, 0.0, 1.001], DQuat::IDENTITY)
    )
    .is_none());
    // Edge-edge just apart: the face axes overlap, only an edge axis separates.
    let s2 = 2f64.sqrt();
    let (q1, q2) = (
        DQuat::from_rotation_y(std::f64::consts::FRAC_PI_4),
        DQuat::from_rotation_x(std::f64::consts::FRAC_PI_4),
    );
    assert!(contact_polyhedron_polyhedron(
        &c,
        &pose([0.0; 3], q1),
        &c,
        &pose([0.0, 0.0, s2 + 1e-3], q2)
    )
    .is_none());
}

fn random_shape(rng: &mut SplitMix64) -> Vec<[f64; 3]> {
    let s = 0.5 + rng.next_f64();
    let pts = match rng.next_u64() % 8 {
        0 => builtin::cuboid(0.5, 0.5, 0.5),
        1 => builtin::cuboid(
            0.3 + rng.next_f64(),
            0.3 + rng.next_f64(),
            0.3 + rng.next_f64(),
        ),
        2 => builtin::tetrahedron(1.5),
        3 => builtin::octahedron(1.2),
        4 => builtin::icosahedron(),
        5 => builtin::hexagonal_prism(),
        6 => builtin::corn(),
        _ => builtin::dodecahedron(),
    };
    pts.into_iter()
        .map(|p| [p[0] * s, p[1] * s, p[2] * s])
        .collect()
}

fn random_quat(rng: &mut SplitMix64) -> DQuat {
    let v: Vec<f64> = (0..4).map(|_| rng.next_f64() * 2.0 - 1.0).collect();
    DQuat::from_xyzw(v[0], v[1], v[2], v[3]).normalize()
}

/// Two bodies turned at random, the second's centre in a random direction
/// at 0.3 to 1 of `reach` (the sum of the bounding radii) from the first's
/// at the origin: from deep overlap to just apart.
fn random_poses(rng: &mut SplitMix64, reach: f64) -> (Pose<f64>, Pose<f64>) {
    let (qa, qb) = (random_quat(rng), random_quat(rng));
    let dir = DVec3::new(
        rng.next_f64() - 0.5,
        rng.next_f64() - 0.5,
        rng.next_f64() - 0.5,
    )
    .normalize();
    let dist = reach * (0.3 + 0.7 * rng.next_f64());
    (pose([0.0; 3], qa), pose((dir * dist).to_array(), qb))
}

/// The exact penetration depth of two overlapping convex polyhedra by
/// brute force: the least overlap of their projections over every face
/// normal of either and every cross product of an edge of one with an edge
/// of the other (a superset of the Minkowski difference's face normals;
/// along any direction the overlap is at least the depth).
fn sat_depth(ha: &ConvexHull, p1: &Pose<f64>, hb: &ConvexHull, p2: &Pose<f64>) -> f64 {
    let world = |h: &ConvexHull, p: &Pose<f64>| -> Vec<DVec3> {
        h.vertices
            .iter()
            .map(|v| p.rot * DVec3::from(*v) + p.pos)
            .collect()
    };
    let (wa, wb) = (world(ha, p1), world(hb, p2));
    let span = |w: &[DVec3], n: DVec3| {
        w.iter().fold((f64::MAX, f64::MIN), |(lo, hi), v| {
            (lo.min(v.dot(n)), hi.max(v.dot(n)))
        })
    };
    let overlap = |n: DVec3| {
        let n = n.normalize();
        let ((alo, ahi), (blo, bhi)) = (span(&wa, n), span(&wb, n));
        (ahi - blo).min(bhi - alo)
    };
    let edge = |h: &ConvexHull, p: &Pose<f64>, e: &[usize; 2]| {
        p.rot * (DVec3::from(h.vertices[e[1]]) - DVec3::from(h.vertices[e[0]]))
    };
    let mut depth = f64::MAX;
    for f in &ha.faces {
        depth = depth.min(overlap(p1.rot * DVec3::from(f.normal)));
    }
    for f in &hb.faces {
        depth = depth.min(overlap(p2.rot * DVec3::from(f.normal)));
    }
    for ea in &ha.edges {
        for eb in &hb.edges {
            let n = edge(ha, p1, ea).cross(edge(hb, p2, eb));
            if n.length() > 1e-9 {
                depth = depth.min(overlap(n));
            }
        }
    }
    depth
}

/// Thousands of random shape pairs and poses, against parry3d's contact
/// (GJK/EPA) query. Penetration depth and normal must agree. Reported
/// distribution, and bounds: the depth within 1e-6 of the larger body's
/// size for 99 % of the pairs; the normals within 1e-3 rad for 99 %
/// (where two axes nearly tie, both normals are valid and the two queries
/// may pick different ones: the 1 % allowance). EPA's depth is itself off
/// by up to 1.5e-3 of the size in deep overlaps (a six-faced body
/// half a body deep in a dodecahedron), so for every pair the depth is
/// also held to the exact one of [`sat_depth`]: at least it, and above it
/// by no more than the query's preference for face axes (1e-5 of the sum
/// of the bounding radii).
#[test]
fn agrees_with_parry3d() {
    use parry3d_f64::math::{Pose as PPose, Rot3, Vector as PVec};
    use parry3d_f64::shape::ConvexPolyhedron;
    let mut rng = SplitMix64(2024);
    let mut depth_err = Vec::new();
    let mut angle_err = Vec::new();
    let mut worst_exact = 0f64;
    let mut tested = 0;
    while tested < 3000 {
        let (pa, pb) = (random_shape(&mut rng), random_shape(&mut rng));
        let (sa, ha) = shape(&pa);
        let (sb, hb) = shape(&pb);
        let reach = ha.bounding_radius() + hb.bounding_radius();
        let (p1, p2) = random_poses(&mut rng, reach);
        let to_p = |h: &ConvexHull| {
            let pts: Vec<PVec> = h
                .vertices
                .iter()
                .map(|v| PVec::new(v[0], v[1], v[2]))
                .collect();
            ConvexPolyhedron::from_convex_hull(&pts).unwrap()
        };
        let (ca, cb) = (to_p(&ha), to_p(&hb));
        let pp = |p: &Pose<f64>| {
            PPose::from_parts(
                PVec::new(p.pos.x, p.pos.y, p.pos.z),
                Rot3::from_xyzw(p.rot.x, p.rot.y, p.rot.z, p.rot.w),
            )
        };
        let oracle = parry3d_f64::query::contact(&pp(&p1), &ca, &pp(&p2), &cb, 0.0).unwrap();
        let ours = contact_polyhedron_polyhedron(&sa, &p1, &sb, &p2);
        match (oracle, ours) {
            (None, None) => continue,
            (Some(o), None) if -o.dist < 1e-9 => continue,
            (None, Some(c)) if c.overlap < 1e-9 => continue,
            (Some(o), Some(c)) => {
                let scale = reach;
                depth_err.push((c.overlap - (-o.dist)).abs() / scale);
                let exact = sat_depth(&ha, &p1, &hb, &p2);
                assert!(
                    c.overlap >= exact - 1e-12 * scale
                        && c.overlap <= exact + 1e-5 * reach + 1e-12 * scale,
                    "depth {} against the exact {exact} (parry {})",
                    c.overlap,
                    -o.dist
                );
                worst_exact = worst_exact.max((c.overlap - exact) / scale);
                let on = DVec3::new(o.normal1.x, o.normal1.y, o.normal1.z);
                angle_err.push(on.angle_between(c.normal12));
                tested += 1;
            }
            (o, c) => panic!(
                "disagree on touching: parry {:?}, ours {:?}",
                o.map(|o| o.dist),
                c.map(|c| c.overlap)
            ),
        }
    }
    let pct = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v[((v.len() - 1) as f64 * q) as usize]
    };
    let (d50, d99, dmax) = (
        pct(&mut depth_err, 0.5),
        pct(&mut depth_err, 0.99),
        pct(&mut depth_err, 1.0),
    );
    let (a50, a99, amax) = (
        pct(&mut angle_err, 0.5),
        pct(&mut angle_err, 0.99),
        pct(&mut angle_err, 1.0),
    );
    eprintln!("depth error / size: median {d50:.2e}, 99% {d99:.2e}, max {dmax:.2e}");
    eprintln!("normal angle (rad): median {a50:.2e}, 99% {a99:.2e}, max {amax:.2e}");
    eprintln!("depth above the exact / size: max {worst_exact:.2e}; against parry max {dmax:.2e}");
    assert!(d99 < 1e-6, "depth disagreement too large");
    assert!(a99 < 1e-3, "normal disagreement too large");
}

/// The near-parallel flag against brute force: every edge pair of the two
/// bodies in the world frame, with parry3d's segment distance, flags a
/// contact whose edges lie within `NEAR_PARALLEL_SIN` of parallel and
/// within twice the depth plus the tolerance of each other (the flag's
/// definition). Half the poses turn an edge of the second body to within
/// 0-6 degrees of one of the first's and put the two edges together, so
/// that both answers occur often; pairs within 1e-9 of either threshold
/// are left out, where the two computations may round differently.
#[test]
fn near_parallel_flag_matches_brute_force() {
    use blaze_kernels::query::{contact_polyhedron_polyhedron_flagged, NEAR_PARALLEL_SIN};
    use parry3d_f64::math::{Pose as PPose, Vector as PVec};
    use parry3d_f64::shape::Segment;
    let mut rng = SplitMix64(77);
    let (mut flagged, mut clear) = (0, 0);
    let world_edges = |h: &ConvexHull, p: &Pose<f64>| -> Vec<(DVec3, DVec3)> {
        h.edges
            .iter()
            .map(|e| {
                let v = |k: usize| p.pos + p.rot * DVec3::from_array(h.vertices[k]);
                (v(e[0]), v(e[1]))
            })
            .collect()
    };
    for case in 0..4000 {
        let (sa, ha) = shape(&random_shape(&mut rng));
        let (sb, hb) = shape(&random_shape(&mut rng));
        let qa = random_quat(&mut rng);
        let pa = pose([0.0; 3], qa);
        let pb = if case % 2 == 0 {
            let ea = &world_edges(&ha, &pa)[(rng.next_u64() as usize) % ha.edges.len()];
            let eb = hb.edges[(rng.next_u64() as usize) % hb.edges.len()];
            let (b0, b1) = (
                DVec3::from_array(hb.vertices[eb[0]]),
                DVec3::from_array(hb.vertices[eb[1]]),
            );
            let dir_a = (ea.1 - ea.0).normalize();
            let tilt = (6.0 * rng.next_f64()).to_radians();
            let target = DQuat::from_axis_angle(dir_a.any_orthonormal_vector(), tilt) * dir_a;
            let spin = DQuat::from_axis_angle(
                (b1 - b0).normalize(),
                std::f64::consts::TAU * rng.next_f64(),
            );
            let qb = DQuat::from_rotation_arc((b1 - b0).normalize(), target) * spin;
            let mid_a = (ea.0 + ea.1) * 0.5;
            let size = ha.bounding_radius() + hb.bounding_radius();
            let at = mid_a + mid_a.normalize() * size * (0.1 * rng.next_f64() - 0.05);
            pose((at - qb * ((b0 + b1) * 0.5)).to_array(), qb)
        } else {
            let dir = random_quat(&mut rng) * DVec3::X;
            let dist = (ha.bounding_radius() + hb.bounding_radius()) * (0.3 + 0.7 * rng.next_f64());
            pose((dir * dist).to_array(), random_quat(&mut rng))
        };
        let Some((c, flag)) = contact_polyhedron_polyhedron_flagged(&sa, &pa, &sb, &pb) else {
            continue;
        };
        let tol = 1e-3 * (sa.bound_radius + sb.bound_radius) * 1e-2;
        let reach = 2.0 * c.overlap + tol;
        let seg = |e: &(DVec3, DVec3)| {
            Segment::new(
                PVec::new(e.0.x, e.0.y, e.0.z),
                PVec::new(e.1.x, e.1.y, e.1.z),
            )
        };
        let (mut oracle, mut borderline) = (false, false);
        let edges_b = world_edges(&hb, &pb);
        for ea in &world_edges(&ha, &pa) {
            for eb in &edges_b {
                let (da, db) = ((ea.1 - ea.0).normalize(), (eb.1 - eb.0).normalize());
                let sin = da.cross(db).length();
                if (sin - NEAR_PARALLEL_SIN).abs() < 1e-9 {
                    borderline = true;
                }
                if sin >= NEAR_PARALLEL_SIN {
                    continue;
                }
                let dist = parry3d_f64::query::distance(
                    &PPose::IDENTITY,
                    &seg(ea),
                    &PPose::IDENTITY,
                    &seg(eb),
                )
                .unwrap()
                .distance;
                if (dist - reach).abs() < 1e-9 {
                    borderline = true;
                }
                oracle |= dist <= reach;
            }
        }
        if borderline {
            continue;
        }
        assert_eq!(
            flag, oracle,
            "case {case}: flag {flag}, brute force {oracle}, depth {}",
            c.overlap
        );
        if flag {
            flagged += 1;
        } else {
            clear += 1;
        }
    }
    eprintln!("near-parallel contacts: {flagged} flagged, {clear} not");
    assert!(
        flagged >= 200 && clear >= 200,
        "too few of one kind: {flagged} flagged, {clear} not"
    );
}

/// The edge query sorts the faces once per run of parallel edges
/// (`ConvexShape::edge_turn`); with the runs struck from the table it sorts
/// them for every edge, as it did before runs. Both must find the same
/// contact, flag included, for shapes with runs (cubes, boxes,
/// octahedra, prisms, corn) in thousands of poses from just apart to deep.
#[test]
fn edge_runs_change_no_contact() {
    use blaze_kernels::query::contact_polyhedron_polyhedron_flagged;
    use blaze_kernels::shape::EDGE_OWN;
    let strip = |s: &ConvexShape<f64>| {
        let mut t = *s;
        t.edge_turn = [EDGE_OWN; blaze_kernels::shape::MAX_EDGES];
        t.n_edge_runs = t.n_edges;
        t
    };
    let mut rng = SplitMix64(515);
    let (mut touching, mut with_runs) = (0, 0);
    for _ in 0..6000 {
        let (sa, ha) = shape(&random_shape(&mut rng));
        let (sb, hb) = shape(&random_shape(&mut rng));
        let reach = ha.bounding_radius() + hb.bounding_radius();
        let (p1, p2) = random_poses(&mut rng, reach);
        let ours = contact_polyhedron_polyhedron_flagged(&sa, &p1, &sb, &p2);
        let plain = contact_polyhedron_polyhedron_flagged(&strip(&sa), &p1, &strip(&sb), &p2);
        with_runs += (sb.n_edge_runs < sb.n_edges) as usize;
        match (ours, plain) {
            (None, None) => {}
            (Some((c, f)), Some((d, g))) => {
                touching += 1;
                assert_eq!(f, g, "flag");
                assert!(
                    (c.overlap - d.overlap).abs() <= 1e-12 * reach,
                    "depth {} vs {}",
                    c.overlap,
                    d.overlap
                );
                assert!(c.normal12.angle_between(d.normal12) <= 1e-9, "normal");
                assert!((c.point - d.point).length() <= 1e-9 * reach, "point");
            }
            (a, b) => panic!(
                "touching with runs: {}, without: {}",
                a.is_some(),
                b.is_some()
            ),
        }
    }
    assert!(
        touching > 2000 && with_runs > 3000,
        "{touching} touching, {with_runs} with runs"
    );
}
