//! `blaze study`: the sweep's accuracy follows the integrator's order, the
//! Pareto front is the set no other point beats on both axes, and the
//! report files are written.

mod common;

use blaze_host::engine::sim::Device;
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_host::tools::study::{parse_vary, run_study, write_report, Setting};

#[test]
fn dt_sweep_converges_at_second_order_and_marks_the_front() {
    let model = parse_scene(
        include_str!("../scenes/free-fall-drag.toml"),
        "ff",
        &LoadOptions::default(),
    )
    .unwrap();
    let axes = vec![
        parse_vary("dt=1e-2,1e-3").unwrap(),
        parse_vary("precision=f64").unwrap(),
    ];
    let r = run_study(&model, &axes, Device::Cpu).unwrap();
    assert_eq!(r.points.len(), 2);
    let (coarse, fine) = (&r.points[0], &r.points[1]);
    assert_eq!(coarse.settings[0], Setting::Dt(1e-2));
    // Second order: 10x smaller dt, about 100x smaller error (the
    // reference at 1e-4 adds 1 % of the fine error).
    let ratio = coarse.error / fine.error;
    assert!((70.0..130.0).contains(&ratio), "error ratio {ratio}");
    // The finer run is more accurate: it is on the front whatever the timings.
    assert!(fine.pareto);
    for p in &r.points {
        let dominated = r.points.iter().any(|q| {
            q.wall_s <= p.wall_s && q.error <= p.error && (q.wall_s < p.wall_s || q.error < p.error)
        });
        assert_eq!(p.pareto, !dominated);
    }
    let dir = common::scratch_dir("study");
    write_report(&r, &dir).unwrap();
    let csv = std::fs::read_to_string(dir.join("study.csv")).unwrap();
    assert!(
        csv.starts_with(
            "dt_s,precision,wall_s,particle_steps_per_s,error,missed_contacts,pareto\n"
        ),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 3);
    let svg = std::fs::read_to_string(dir.join("study.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("<polyline"),
        "chart missing its Pareto front"
    );
}

#[test]
fn bad_vary_is_an_input_error() {
    for bad in [
        "dt",
        "dx=1",
        "dt=-1",
        "precision=f16",
        "sort_interval=0",
        "skin=-1e-3",
    ] {
        let e = parse_vary(bad).unwrap_err();
        assert!(
            e.is_input_error() && e.to_string().contains(bad),
            "{bad}: {e}"
        );
    }
}
