//! The neighbour list with a skin (`grid.skin`): against a fresh search of
//! every pair at every step it misses no contact, in the loose fall and in
//! a bed with a large sphere whose row overflows; its forces are those of
//! the 27-cell scan; the `interval` rule, which ignores how far particles
//! moved, can miss contacts and the check sees it; and bad settings are
//! refused by name. CPU only: the GPU backend has no list yet and refuses
//! a scene with one.

mod common;

use blaze_host::backend::cpu::CpuBackend;
use blaze_host::backend::Backend;
use blaze_host::engine::model::Model;
use blaze_host::engine::sim::{
    build_backend, build_backend_unchecked, count_overlaps, Device, Precision,
};
use blaze_host::scene::builder::{Contact, Particles, SceneBuilder, Wall};
use blaze_host::scene::{parse_scene, LoadOptions};
use blaze_host::tools::bench::{
    bench_model_skin, packing_builder, BenchLaw, BenchShape, Packing, BENCH_RADIUS,
};
use blaze_kernels::neighbours::ROW_OVERFLOW;

fn model(scene: SceneBuilder, name: &str) -> Model {
    parse_scene(&scene.to_toml(), name, &LoadOptions::default()).expect("scene loads")
}

/// The benchmark's loose fall of 1,000 beads, `steps` steps.
fn fall(steps: u64) -> SceneBuilder {
    packing_builder(1000, BenchShape::Sphere, Packing::Loose).steps(steps)
}

/// Steps `b` `steps` times; after each, the contacts its pass found and
/// those a fresh search of every pair finds.
fn contacts_each_step(model: &Model, b: &mut dyn Backend, steps: u64) -> Vec<(u64, u64)> {
    (0..steps)
        .map(|_| {
            b.step().expect("step");
            let found = b.stats().expect("stats").contacts;
            (
                found,
                count_overlaps(model, &b.snapshot().expect("snapshot")),
            )
        })
        .collect()
}

#[test]
fn a_listed_fall_misses_no_contact_and_reuses_its_rows() {
    let m = model(fall(400).skin(0.2 * BENCH_RADIUS), "fall");
    let mut b = build_backend(&m, Device::Cpu, Precision::F64).expect("backend");
    b.reset_phase_times();
    let counts = contacts_each_step(&m, b.as_mut(), 400);
    for (k, &(found, fresh)) in counts.iter().enumerate() {
        assert_eq!(
            found, fresh,
            "step {k}: the list found {found} of {fresh} contacts"
        );
    }
    let total: u64 = counts.iter().map(|c| c.1).sum();
    assert!(
        total > 2000,
        "only {total} contacts over the run: nothing tested"
    );
    let rebuilds = b.phase_times().rebuilds;
    assert!(
        (1..100).contains(&rebuilds),
        "{rebuilds} rebuilds in 400 steps: the rows were not reused"
    );
}

#[test]
fn the_interval_rule_misses_contacts_the_check_sees() {
    let scene = fall(400)
        .skin(0.02 * BENCH_RADIUS)
        .rebuild("interval")
        .sort_interval(50);
    let m = model(scene, "fall-interval");
    let mut b = build_backend(&m, Device::Cpu, Precision::F64).expect("backend");
    let counts = contacts_each_step(&m, b.as_mut(), 400);
    let missed: u64 = counts.iter().map(|&(f, n)| n.saturating_sub(f)).sum();
    assert!(
        missed > 0,
        "a row kept 50 steps with a thin skin missed nothing"
    );
}

/// The same for the benchmark's prisms falling (the dynamic phase's split
/// on the CPU, whose candidates come from the rows): the rows are reused,
/// and the contacts are those of the run without a list, step by step
/// (the bounding spheres are centred where the prisms turn, so a turn
/// moves no bound). Against the fresh search (parry's oracle) both runs
/// disagree on the same few near-parallel pairs at the touching distance.
#[test]
fn a_listed_fall_of_prisms_misses_no_contact() {
    let run = |skin: f64| {
        let scene = packing_builder(300, BenchShape::Polyhedron, Packing::Loose).steps(1200);
        let scene = if skin > 0.0 { scene.skin(skin) } else { scene };
        let m = model(scene, "prisms");
        let mut b = build_backend(&m, Device::Cpu, Precision::F64).expect("backend");
        b.reset_phase_times();
        let counts = contacts_each_step(&m, b.as_mut(), 1200);
        (counts, b.phase_times().rebuilds)
    };
    let ((listed, rebuilds), (scanned, _)) = (run(0.2 * BENCH_RADIUS), run(0.0));
    for (k, (a, b)) in listed.iter().zip(&scanned).enumerate() {
        assert_eq!(
            a.0, b.0,
            "step {k}: {} contacts with the list, {} without",
            a.0, b.0
        );
    }
    let total: u64 = scanned.iter().map(|c| c.0).sum();
    assert!(
        total > 1000,
        "only {total} contacts over the run: nothing tested"
    );
    assert!(
        rebuilds < 240,
        "{rebuilds} rebuilds in 1,200 steps: the rows were not reused"
    );
}

/// The benchmark's fall and its dense bed, with and without a list, in
/// f64, under the viscous law and with tangential history: the rows give
/// the contacts the 27 cells give, but the list rebuilds the grid only
/// now and then, which leaves the slots in other orders (which sums come
/// first), so the runs differ by a few units in the last place, which
/// the collisions carry on.
#[test]
fn a_listed_run_moves_as_the_scanned_one() {
    let end = |packing: Packing, law: BenchLaw, skin: f64| {
        let m = bench_model_skin(1000, BenchShape::Sphere, packing, law, skin).expect("model");
        let mut b = build_backend_unchecked(&m, Device::Cpu, Precision::F64).expect("backend");
        for _ in 0..300 {
            b.step().expect("step");
        }
        let contacts = b.stats().expect("stats").contacts;
        (b.snapshot().expect("snapshot"), contacts)
    };
    for packing in [Packing::Loose, Packing::Dense] {
        for law in [BenchLaw::Viscous, BenchLaw::History] {
            let ((plain, n), (listed, _)) = (end(packing, law, 0.0), end(packing, law, 0.2));
            let worst = plain
                .iter()
                .zip(&listed)
                .map(|(a, b)| {
                    assert_eq!(a.id, b.id);
                    (0..3)
                        .map(|k| (a.pos[k] - b.pos[k]).abs())
                        .fold(0.0, f64::max)
                })
                .fold(0.0, f64::max);
            assert!(n > 0, "{packing:?} {law:?}: no contact at the end");
            assert!(
                worst < 1e-9,
                "{packing:?} {law:?}: positions differ by up to {worst:e} m"
            );
        }
    }
}

/// A 2 cm sphere under a rain of 1 mm beads: more than a row's width of
/// beads lie within its skin, so its row overflows and it scans the grid
/// of the last rebuild around its build position, still missing nothing.
#[test]
fn an_overflowing_row_misses_no_contact() {
    let law = Contact::linear(2.0e3).restitution(0.5).friction(0.3);
    let scene = SceneBuilder::new()
        .dt(2.0e-6)
        .steps(1500)
        .material("m")
        .contact("m", "m", law)
        .sphere_type("big", 0.02, 2500.0, "m")
        .sphere_type("bead", 0.001, 2500.0, "m")
        .wall(Wall::boxed([-0.03, -0.03, 0.0], [0.03, 0.03, 0.08], "m"))
        .particles(Particles::grid("big", [0.0, 0.0, 0.0201], 0.05, [1, 1, 1]))
        .particles(
            Particles::grid("bead", [-0.012, -0.012, 0.0405], 0.00215, [12, 12, 3])
                .velocity_jitter(0.05)
                .velocity([0.0, 0.0, -1.5])
                .seed(3),
        )
        .skin(4.0e-4);
    let m = model(scene, "rain");
    let mut b = CpuBackend::<f64>::new(&m).expect("backend");
    let mut overflowed = false;
    let mut total = 0;
    for k in 0..1500 {
        b.step().expect("step");
        overflowed |= b.neighbour_counts().contains(&ROW_OVERFLOW);
        let found = b.stats().expect("stats").contacts;
        let fresh = count_overlaps(&m, &b.snapshot().expect("snapshot"));
        assert_eq!(found, fresh, "step {k}: the list found {found} of {fresh}");
        total += fresh;
    }
    assert!(overflowed, "no row overflowed: the fallback was not tested");
    assert!(
        total > 1000,
        "only {total} contacts over the run: nothing tested"
    );
}

fn refusal(scene: SceneBuilder) -> String {
    let e =
        parse_scene(&scene.to_toml(), "bad.toml", &LoadOptions::default()).expect_err("refused");
    assert!(e.is_input_error(), "{e}");
    e.to_string()
}

#[test]
fn bad_list_settings_are_refused_by_name() {
    let e = refusal(fall(10).skin(-1e-4));
    assert!(e.contains("grid.skin") && e.contains("-0.0001"), "{e}");
    let e = refusal(fall(10).skin(1e-4).rebuild("sometimes"));
    assert!(e.contains("grid.rebuild") && e.contains("sometimes"), "{e}");
    let e = refusal(fall(10).rebuild("interval"));
    assert!(e.contains("grid.rebuild") && e.contains("grid.skin"), "{e}");
    // Cells must hold a diameter and the skin.
    let e = refusal(fall(10).skin(1e-3).cell_size(2.0 * BENCH_RADIUS));
    assert!(
        e.contains("grid.cell_size") && e.contains("plus grid.skin"),
        "{e}"
    );
    // A skin the positions' rounding could close.
    let m = model(fall(10).skin(1e-12), "thin");
    let e = match build_backend(&m, Device::Cpu, Precision::F32) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a skin of 1e-12 m in f32 was taken"),
    };
    assert!(e.contains("grid.skin") && e.contains("rounded"), "{e}");
}
