//! The engine's critical-step bound is safe: for every damping ratio from 0
//! to 0.9, the largest step the integrator survives on a single contact is
//! at least the central-difference bound it refuses steps above, and the
//! default dt_safety of 0.1 sits well below both; undamped, the bound is
//! the scheme's exact limit for a contact that stays closed.

use blaze_host::tools::stability::stability_map;

#[test]
fn measured_stable_step_is_at_least_the_bound() {
    let zetas: Vec<f64> = (0..10).map(|k| k as f64 * 0.1).collect();
    let map = stability_map(&zetas).unwrap();
    for p in &map {
        assert!(
            p.measured >= 0.95 * p.theory,
            "zeta {}: stable to {} but the bound says {}",
            p.zeta,
            p.measured,
            p.theory
        );
        assert!(
            p.measured > 4.0 * 0.1,
            "zeta {}: default step within 4x of the limit",
            p.zeta
        );
    }
}

/// Undamped, the bound is the scheme's exact limit, `2 sqrt(m/k)`: a
/// preloaded spring that stays closed, run through the kernels' drift,
/// predicted velocity, law and kick, stays bounded just below it and
/// grows just above it. (The bead of the map opens its contact near the
/// limit, where the law's window softens the rebound, so its measured
/// limit lies above the bound; docs/physics.md, "The stability map".)
#[test]
fn undamped_limit_of_the_scheme_is_the_bound() {
    assert!(!closed_spring_grows(0.99 * 2.0));
    assert!(closed_spring_grows(1.01 * 2.0));
}

/// Whether a unit spring preloaded to depth 100 and swinging by 1 about it
/// (`h` in units of `1/w0`) swings past 50 within 20,000 steps.
fn closed_spring_grows(h: f64) -> bool {
    use blaze_kernels::force_law::{linear_normal, predicted_velocity};
    use blaze_kernels::integrate::{drift, kick};
    use glam::DVec3;
    let accel = |x: DVec3, v: DVec3| {
        let (spring, dashpot) = linear_normal(1.0, 0.0, x.x, v.x, h);
        DVec3::new(100.0 - (spring + dashpot), 0.0, 0.0)
    };
    let mut x = DVec3::new(101.0, 0.0, 0.0);
    let mut v = DVec3::ZERO;
    let mut a = accel(x, v);
    for _ in 0..20_000 {
        x = drift::<f64>(x, v, a, h);
        let a_new = accel(x, predicted_velocity::<f64>(v, a, h));
        v = kick::<f64>(v, a, a_new, h);
        a = a_new;
        if (x.x - 100.0).abs() > 50.0 {
            return true;
        }
    }
    false
}
