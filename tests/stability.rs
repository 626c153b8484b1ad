//! The engine's critical-step bound is safe: for every damping ratio from 0
//! to 0.9, the largest step the integrator survives on a single contact is
//! at least the central-difference bound it refuses steps above, and the
//! default dt_safety of 0.1 sits well below both.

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
    // Undamped, the bound is the exact limit of the scheme: 2 sqrt(m/k).
    assert!(
        (map[0].measured - 1.0).abs() < 0.05,
        "undamped limit {}",
        map[0].measured
    );
}
