//! Mesh walls, hoppers and discharge: a sphere meets a triangle mesh as it
//! meets the plane the mesh lies in, also on shared edges and vertices (one
//! contact, not one per triangle); a cube rests on a mesh at the static
//! compression of its four corner springs; a hopper's gate holds until it
//! opens, and every particle is accounted for after discharge. Bad meshes
//! are refused with the file and the triangle named.

mod common;

use std::path::Path;

use blaze_host::engine::run::{run_model, FlowMeter, RunOptions};
use blaze_host::engine::sim::{Device, Precision};
use blaze_host::scene::builder::{
    Contact, Discharge, ParticleType, Particles, SceneBuilder, Shape, Wall,
};
use blaze_host::scene::{load_scene, LoadOptions, Scene};

/// A square floor of half-width 0.1 m at z = 0: four triangles fanning from
/// a centre vertex, so the centre is shared by four and each diagonal by two.
const FAN_FLOOR: &str = "v 0 0 0\nv -0.1 -0.1 0\nv 0.1 -0.1 0\nv 0.1 0.1 0\nv -0.1 0.1 0\nf 1 2 3\nf 1 3 4\nf 1 4 5\nf 1 5 2\n";

/// A bead dropped from 2 cm at (`x`, `y`) onto `wall`.
fn bead_scene(wall: Wall, x: f64, y: f64) -> String {
    SceneBuilder::new()
        .dt(1e-5)
        .duration(0.07)
        .stats_interval(100)
        .material("m")
        .contact("m", "m", Contact::linear(1.0e4).restitution(0.5))
        .sphere_type("bead", 0.005, 2500.0, "m")
        .wall(wall)
        .particles(Particles::list("bead").at([x, y, 0.02]))
        .to_toml()
}

fn run_in(dir: &Path, name: &str, text: &str, device: Device, precision: Precision) -> String {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let Scene { model, output } = Scene::load(&path, &LoadOptions::default()).expect("scene loads");
    let out = dir.join(name);
    run_model(
        &model,
        &output,
        &RunOptions {
            out_dir: out.clone(),
            device,
            precision,
            resume: None,
            wall_limit: None,
        },
        &mut |_| {},
    )
    .expect("runs");
    std::fs::read_to_string(out.join("final.csv")).unwrap()
}

fn z_and_vz(final_csv: &str) -> (f64, f64) {
    let v: Vec<f64> = final_csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    (v[4], v[7])
}

fn sphere_meets_mesh_as_plane(device: Device) {
    let dir = common::scratch_dir(&format!("mesh-floor-{device:?}"));
    std::fs::write(dir.join("floor.obj"), FAN_FLOOR).unwrap();
    let precision = common::best_precision(device);
    // After 0.07 s the bead has hit the floor (at 0.055 s) and is on its
    // way up again: its height and speed carry the whole bounce.
    let (z0, v0) = z_and_vz(&run_in(
        &dir,
        "plane",
        &bead_scene(Wall::floor("m"), 0.0, 0.0),
        device,
        precision,
    ));
    assert!(
        v0 > 0.1,
        "set-up: the bead should be rising after its bounce, v_z = {v0}"
    );
    let tol = if precision == Precision::F64 {
        1e-9
    } else {
        1e-5
    };
    // Inside a face, on the diagonal two triangles share, on the vertex
    // four share.
    for (name, x, y) in [
        ("face", 0.03, 0.01),
        ("edge", 0.04, 0.04),
        ("vertex", 0.0, 0.0),
    ] {
        let (z, v) = z_and_vz(&run_in(
            &dir,
            name,
            &bead_scene(Wall::mesh("floor.obj", "m"), x, y),
            device,
            precision,
        ));
        assert!(
            (z - z0).abs() < tol && (v - v0).abs() < tol * 100.0,
            "{name}: z {z} v {v}, plane: z {z0} v {v0}"
        );
    }
}
test_device!(sphere_meets_mesh_as_plane_test, sphere_meets_mesh_as_plane);

fn cube_rests_on_mesh(device: Device) {
    let dir = common::scratch_dir(&format!("mesh-cube-{device:?}"));
    std::fs::write(dir.join("floor.obj"), FAN_FLOOR).unwrap();
    let (k, a, rho) = (1.0e4, 0.01, 2500.0);
    let text = SceneBuilder::new()
        .dt_auto()
        .duration(0.5)
        .material("m")
        .contact("m", "m", Contact::linear(k).restitution(0.1))
        .particle_type(ParticleType::new("cube", Shape::Box([a; 3]), rho, "m"))
        .wall(Wall::mesh("floor.obj", "m"))
        .particles(Particles::list("cube").at([0.013, 0.021, a + 1e-5]))
        .to_toml();
    let (z, v) = z_and_vz(&run_in(
        &dir,
        "cube",
        &text,
        device,
        common::best_precision(device),
    ));
    // Four corners, each a spring k: static compression m g / (4 k).
    let m = rho * 8.0 * a * a * a;
    let delta = m * 9.81 / (4.0 * k);
    assert!(
        (a - z - delta).abs() < 0.02 * delta && v.abs() < 1e-4,
        "sunk {} m, expected {delta} m (v {v})",
        a - z
    );
}
test_device!(cube_rests_on_mesh_test, cube_rests_on_mesh);

/// Beads on a jittered grid in a hopper whose gate opens at `gate`,
/// removed below the outlet.
fn hopper_scene(gate: f64) -> String {
    let hopper = Wall::hopper([0.0; 3], [0.08, 0.08], [0.04, 0.04], 0.1, "m")
        .converging_height(0.03)
        .gate_open(gate);
    SceneBuilder::new()
        .dt_auto()
        .duration(0.8)
        .stats_interval(200)
        .discharge(Discharge::below(-0.03).remove(true).window(0.1))
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(1.0e4).restitution(0.3).friction(0.3),
        )
        .sphere_type("bead", 0.005, 2500.0, "m")
        .wall(hopper)
        .particles(
            Particles::grid("bead", [-0.03, -0.03, 0.04], 0.012, [6, 6, 3])
                .jitter(0.3)
                .seed(3),
        )
        .to_toml()
}

fn hopper_gate_and_discharge(device: Device) {
    let dir = common::scratch_dir(&format!("hopper-{device:?}"));
    let gate = 0.3;
    let path = dir.join("hopper.toml");
    std::fs::write(&path, hopper_scene(gate)).unwrap();
    let Scene { model, output } = Scene::load(&path, &LoadOptions::default()).unwrap();
    let out = dir.join("out");
    run_model(
        &model,
        &output,
        &RunOptions {
            out_dir: out.clone(),
            device,
            precision: Precision::F32,
            resume: None,
            wall_limit: None,
        },
        &mut |_| {},
    )
    .unwrap();
    let stats = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let head: Vec<&str> = stats.lines().next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, d, m) = (col("time_s"), col("discharged"), col("discharged_mass_kg"));
    let rows: Vec<Vec<f64>> = stats
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let mass = model.types[0].mass;
    for r in &rows {
        // Nothing leaves while the gate is closed, and the mass is the count's.
        if r[t] < gate {
            assert_eq!(
                r[d], 0.0,
                "discharge at t = {} before the gate opened",
                r[t]
            );
        }
        assert!(
            (r[m] - r[d] * mass).abs() < 1e-6 * mass * (1.0 + r[d]),
            "mass {} for {} particles",
            r[m],
            r[d]
        );
    }
    let last = rows.last().unwrap();
    assert!(last[d] >= 100.0, "only {} of 108 discharged", last[d]);
    // Every particle is either removed (type with bit 31) or still inside.
    let fin = std::fs::read_to_string(out.join("final.csv")).unwrap();
    let removed = fin
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1).unwrap().parse::<u32>().unwrap() >= 1 << 31)
        .count();
    assert_eq!(removed as f64, last[d]);
    let frames = std::fs::read_dir(out.join("plots")).unwrap().count();
    assert!(frames >= 3, "plots missing");
}
test_device!(hopper_gate_and_discharge_test, hopper_gate_and_discharge);

#[test]
fn flow_meter_is_exact_for_a_steady_flow() {
    let mut f = FlowMeter::default();
    // 2 kg/s from t = 0.05 s, sampled unevenly.
    let mut last = 0.0;
    for k in 0..200 {
        let t = 0.001 * k as f64 + 0.0004 * ((k * 7) % 3) as f64;
        last = f.rate(t, 2.0 * (t - 0.05f64).max(0.0), 0.1);
        if t > 0.16 {
            assert!((last - 2.0).abs() < 1e-9, "rate {last} at {t}");
        }
    }
    assert!((last - 2.0).abs() < 1e-9);
}

fn scene_error(dir: &Path, obj: &str) -> String {
    std::fs::write(dir.join("bad.obj"), obj).unwrap();
    let text = bead_scene(Wall::mesh("bad.obj", "m"), 0.0, 0.0);
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let e = load_scene(&path, &LoadOptions::default()).unwrap_err();
    assert!(e.is_input_error());
    e.to_string()
}

#[test]
fn bad_meshes_are_refused_by_name() {
    let dir = common::scratch_dir("bad-mesh");
    let e = scene_error(
        &dir,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 0 -1\nf 1 2 3\nf 1 2 4\nf 1 2 5\n",
    );
    assert!(
        e.contains("bad.obj")
            && e.contains("wall[0].file")
            && e.contains("not manifold")
            && e.contains("triangle 2"),
        "{e}"
    );
    let e = scene_error(&dir, "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
    assert!(e.contains("triangle 0") && e.contains("degenerate"), "{e}");
    let e = scene_error(&dir, "v 0 0 0\nv 1 0 0\nf 1 2 7\n");
    assert!(e.contains("line 3") && e.contains("names no vertex"), "{e}");
}

/// A floor triangle x >= 0, z = 0, normal up, its edge along x = 0 (edge
/// 2, c-a) marked as `crease` (0: a boundary).
fn floor_triangle(crease: u32) -> blaze_kernels::params::Triangle<f64> {
    use blaze_kernels::params::{TRI_ENABLED, TRI_OWNS_EDGE0};
    use glam::DVec3;
    blaze_kernels::params::Triangle {
        a: DVec3::new(0.0, -1.0, 0.0),
        b: DVec3::new(1.0, -1.0, 0.0),
        c: DVec3::new(0.0, 1.0, 0.0),
        normal: DVec3::Z,
        wall: 0,
        flags: TRI_ENABLED | (7 * TRI_OWNS_EDGE0) | (crease << 2),
    }
}

/// The contacts of a cube of half-size 1 cm centred at `pos` with `tri`.
fn cube_contacts(
    pos: glam::DVec3,
    tri: &blaze_kernels::params::Triangle<f64>,
) -> Vec<blaze_kernels::force_law::ContactGeom<f64>> {
    use blaze_host::scene::shapes::{builtin, ConvexHull};
    use blaze_kernels::query::{contact_polyhedron_triangle, Pose};
    let hull = ConvexHull::from_points(&builtin::cuboid(0.01, 0.01, 0.01)).unwrap();
    let shape = hull.to_kernel::<f64>();
    let pose = Pose {
        pos,
        rot: glam::DQuat::IDENTITY,
    };
    let mut out = Vec::new();
    contact_polyhedron_triangle(&shape, &pose, tri, |_, c| out.push(c));
    out
}

/// A cube's lowest corners pushed 2 mm into a floor triangle just past the
/// triangle's edge, where a wall rises (a concave crease), are contacts of
/// depth 2 mm; 5 mm past the edge, beyond their depth, they are not.
#[test]
fn vertex_just_past_a_concave_edge_is_caught() {
    use blaze_kernels::params::TRI_EDGE_ABOVE0;
    let tri = floor_triangle(TRI_EDGE_ABOVE0);
    // The cube's -x bottom corners at x = -past, its +x ones well inside;
    // all four 2 mm deep.
    for (past, expect) in [(1e-4, 4), (5e-3, 2)] {
        let depths: Vec<f64> = cube_contacts(glam::DVec3::new(0.01 - past, 0.0, 0.01 - 2e-3), &tri)
            .iter()
            .map(|c| c.depth)
            .collect();
        assert!(
            depths.iter().all(|d| (d - 2e-3).abs() < 1e-12),
            "{depths:?}"
        );
        assert_eq!(
            depths.len(),
            expect,
            "past the edge by {past}: depths {depths:?}"
        );
    }
}

/// At a boundary edge (an outlet's rim) the triangle is not grown: a corner
/// past the rim is a contact only if the segment from the centre to it went
/// through the sheet (the cube resting on the floor, its face 0.1 mm over
/// the rim), not once the centre is over the rim (the cube tipping into the
/// outlet). The rim itself, running through the cube, is one edge contact
/// through the nearest face: the -x face when it is 0.1 mm inside it, the
/// bottom face, 2 mm deep, when it runs under the cube's centre.
#[test]
fn rim_edge_cuts_a_face_and_no_corner_past_it_is_caught() {
    use glam::DVec3;
    let tri = floor_triangle(0);
    let cases = [
        // (centre, depth and normal of the edge contact, corners in contact)
        (DVec3::new(0.01 - 1e-4, 0.0, 0.008), 1e-4, DVec3::NEG_X, 4),
        (DVec3::new(0.0, 0.0, 0.008), 2e-3, DVec3::NEG_Z, 2),
    ];
    for (pos, depth, normal, n_corners) in cases {
        let cs = cube_contacts(pos, &tri);
        // The edge's contact is at the middle of its inside part, y = 0;
        // the corners are at y = +-1 cm.
        let (edge, corners): (Vec<&_>, Vec<&_>) = cs.iter().partition(|c| c.point.y.abs() < 1e-9);
        // The bottom corners, 2 mm deep, and the edge.
        assert_eq!(corners.len(), n_corners, "{cs:?}");
        for c in &corners {
            assert!((c.depth - 2e-3).abs() < 1e-12, "{cs:?}");
            assert!(n_corners == 4 || c.point.x > 0.0, "{cs:?}");
        }
        assert_eq!(edge.len(), 1, "{cs:?}");
        assert!((edge[0].depth - depth).abs() < 1e-12, "{cs:?}");
        assert!((edge[0].normal12 - normal).length() < 1e-12, "{cs:?}");
        // Halfway between the edge's inside midpoint and the face.
        let on_edge = DVec3::new(0.0, 0.0, 0.0);
        let expect = on_edge + normal * (depth / 2.0);
        assert!((edge[0].point - expect).length() < 1e-12, "{:?}", edge[0]);
    }
    // Lifted clear of the floor, the cube meets nothing.
    assert!(cube_contacts(DVec3::new(0.0, 0.0, 0.0101), &tri).is_empty());
}

/// A flat-bottomed hopper's mesh is conforming: its only boundary edges are
/// the outlet's rim and the walls' tops, and every crease where a wall meets
/// the bottom is concave seen from inside the bin.
#[test]
fn hopper_mesh_edges_are_marked() {
    use blaze_host::scene::mesh::{check_mesh, hopper_triangles, HopperSpec};
    use blaze_kernels::params::{TRI_EDGE_ABOVE0, TRI_EDGE_BELOW0, TRI_EDGE_FLAT0};
    let spec = HopperSpec {
        outlet_centre: [0.0, 0.0, 0.0],
        bin: [0.4, 0.3],
        outlet: [0.1, 0.08],
        height: 0.5,
        converging_height: 0.0,
        bottom_angle_deg: 5.0,
    };
    let (walls, _gate) = hopper_triangles(&spec);
    let flags = check_mesh(&walls).unwrap();
    let (mut rim, mut tops, mut creases) = (0, 0, 0);
    for (t, f) in walls.iter().zip(&flags) {
        let n = (glam::DVec3::from(t[1]) - glam::DVec3::from(t[0]))
            .cross(glam::DVec3::from(t[2]) - glam::DVec3::from(t[0]))
            .normalize();
        // Inside the bin: the centre line, half way up.
        let inside = glam::DVec3::new(0.0, 0.0, 0.25);
        let facing_in = n.dot(inside - glam::DVec3::from(t[0])) > 0.0;
        for e in 0..3 {
            let (p, q) = (glam::DVec3::from(t[e]), glam::DVec3::from(t[(e + 1) % 3]));
            let bits = (f >> e) & (TRI_EDGE_ABOVE0 | TRI_EDGE_BELOW0 | TRI_EDGE_FLAT0);
            let on_rim = p.x.abs().max(q.x.abs()) <= 0.05 + 1e-12
                && p.y.abs().max(q.y.abs()) <= 0.04 + 1e-12
                && (p.x.abs() == 0.05 && q.x.abs() == 0.05
                    || p.y.abs() == 0.04 && q.y.abs() == 0.04);
            let top = p.z > 0.45 && q.z > 0.45;
            if bits == 0 {
                assert!(on_rim || top, "boundary edge {p} - {q}");
                rim += on_rim as usize;
                tops += top as usize;
            }
            let vertical = n.z.abs() < 1e-9;
            let at_bottom = p.z < 0.1 && q.z < 0.1 && (p - q).z.abs() < 0.05 && !vertical;
            let wall_floor =
                (p.x.abs() == 0.2 && q.x.abs() == 0.2) || (p.y.abs() == 0.15 && q.y.abs() == 0.15);
            if at_bottom && wall_floor {
                let concave = if facing_in {
                    TRI_EDGE_ABOVE0
                } else {
                    TRI_EDGE_BELOW0
                };
                assert_eq!(bits, concave, "floor edge {p} - {q}");
                creases += 1;
            }
        }
    }
    // Rim: four sides; tops: four walls cut in three.
    assert_eq!((rim, tops), (4, 12));
    // Floor-wall creases: each wall's three bottom pieces.
    assert_eq!(creases, 12);
}
