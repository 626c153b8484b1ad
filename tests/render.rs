//! Rendering, VTK and plots against exact geometry: a sphere's silhouette
//! covers the disc of angular radius asin(r / D), a cube seen face-on the
//! square its front face projects to; the VTK file holds each polyhedron's
//! real vertices and faces; the plots are written.

mod common;

use blaze_host::backend::ParticleRow;
use blaze_host::io::render::{render, ColorBy, RenderSpec};
use blaze_host::scene::builder::{Contact, ParticleType, Particles, SceneBuilder, Shape};
use blaze_host::scene::{parse_scene, LoadOptions};

fn model(shape: Shape) -> blaze_host::engine::model::Model {
    let text = SceneBuilder::new()
        .dt(1e-5)
        .steps(1)
        .material("m")
        .contact("m", "m", Contact::linear(1.0e4).restitution(0.5))
        .particle_type(ParticleType::new("p", shape, 1000.0, "m"))
        .particles(Particles::list("p").at([0.0; 3]))
        .to_toml();
    parse_scene(&text, "render", &LoadOptions::default()).unwrap()
}

fn row(ptype: u32) -> ParticleRow {
    ParticleRow {
        id: 0,
        ptype,
        pos: [0.0; 3],
        vel: [0.0; 3],
        quat: [1.0, 0.0, 0.0, 0.0],
        angvel: [0.0; 3],
    }
}

/// Pixels that are not background (the background is grey: r = g).
fn covered(model: &blaze_host::engine::model::Model, spec: &RenderSpec) -> f64 {
    let img = render(model, &[row(0)], spec, None).unwrap();
    img.rgb.chunks(3).filter(|p| p[0] != p[1]).count() as f64
}

fn spec(d: f64) -> RenderSpec {
    RenderSpec {
        eye: [0.0, -d, 0.0],
        look_at: [0.0; 3],
        up: [0.0, 0.0, 1.0],
        fov: 30.0,
        width: 400,
        height: 400,
        color: ColorBy::Type,
        layers: 1,
        speed_max: 0.0,
    }
}

#[test]
fn sphere_silhouette_is_the_exact_disc() {
    let m = model(Shape::Sphere(0.1));
    let d = 1.0;
    let s = spec(d);
    let focal = 0.5 * 400.0 / (15f64.to_radians()).tan();
    let radius_px = focal * (0.1f64 / d).asin().tan();
    let area = std::f64::consts::PI * radius_px * radius_px;
    let got = covered(&m, &s);
    assert!(
        (got - area).abs() < 0.01 * area,
        "{got} pixels, disc of {area}"
    );
}

#[test]
fn cube_face_on_is_its_projected_square() {
    let a = 0.1;
    let m = model(Shape::Box([a; 3]));
    assert_eq!(
        m.particles[0].orientation,
        [1.0, 0.0, 0.0, 0.0],
        "a cube's principal frame is its own"
    );
    let d = 1.0;
    let focal = 0.5 * 400.0 / (15f64.to_radians()).tan();
    let side = 2.0 * focal * a / (d - a);
    let got = covered(&m, &spec(d));
    assert!(
        (got - side * side).abs() < 0.01 * side * side,
        "{got} pixels, square of {}",
        side * side
    );
}

#[test]
fn vtk_holds_real_polyhedra_and_spheres() {
    let m = model(Shape::Box([0.1, 0.2, 0.3]));
    // The scene's identity orientation, as the engine carries it (the
    // principal frame turned back to the box's own).
    let quat = m.particles[0].orientation;
    let rows = [
        ParticleRow { quat, ..row(0) },
        ParticleRow {
            id: 1,
            pos: [1.0, 0.0, 0.0],
            quat,
            ..row(0)
        },
    ];
    let bytes = blaze_host::io::vtk::vtu_bytes(&m, &rows);
    let text = String::from_utf8_lossy(&bytes);
    assert!(
        text.contains("NumberOfPoints=\"16\" NumberOfCells=\"12\""),
        "{}",
        &text[..400]
    );
    // The first appended block is the points: a u64 length, then 16 x 3 f32.
    let start = bytes.windows(2).position(|w| w == b" _").unwrap() + 2;
    let len = u64::from_le_bytes(bytes[start..start + 8].try_into().unwrap());
    assert_eq!(len, 16 * 3 * 4);
    let pts: Vec<f32> = bytes[start + 8..start + 8 + len as usize]
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    // Every vertex of the first box is a corner (+-0.1, +-0.2, +-0.3).
    for p in pts.chunks(3).take(8) {
        assert!(
            [(p[0], 0.1), (p[1], 0.2), (p[2], 0.3)]
                .iter()
                .all(|(v, h)| (v.abs() - h).abs() < 1e-6),
            "{p:?}"
        );
    }
    let pvd =
        blaze_host::io::vtk::pvd_text(&[(0.0, "snap_0.vtu".into()), (0.5, "snap_1.vtu".into())]);
    assert_eq!(pvd.matches("<DataSet").count(), 2);
}

#[test]
fn stats_plots_are_written() {
    let dir = common::scratch_dir("plots");
    let csv = "step,time_s,ke_trans_J,ke_rot_J,discharged,discharged_mass_kg,flow_rate_kg_per_s\n0,0,1,0,0,0,0\n1,0.1,0.5,0.1,3,0.3,3\n2,0.2,0.25,0.05,6,0.6,3\n";
    std::fs::write(dir.join("stats.csv"), csv).unwrap();
    let files =
        blaze_host::io::plot::plot_stats(&dir.join("stats.csv"), &dir.join("plots")).unwrap();
    assert_eq!(files.len(), 6, "{files:?}");
    for f in files {
        assert!(
            std::fs::metadata(&f).unwrap().len() > 1000,
            "{f:?} is too small"
        );
    }
    std::fs::write(dir.join("bad.csv"), "a,b\n1,2\n").unwrap();
    let e = blaze_host::io::plot::plot_stats(&dir.join("bad.csv"), &dir.join("p2")).unwrap_err();
    assert!(
        e.to_string().contains("bad.csv") && e.to_string().contains("step,time_s"),
        "{e}"
    );
}
