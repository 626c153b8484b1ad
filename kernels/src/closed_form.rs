//! Closed forms of the linear spring-dashpot, in f64, for setting up a scene
//! (restitution to damping, the critical time step) and as the oracle of the
//! impact verification. Host-only: they need `ln` and `exp`.
//!
//! For a contact of effective mass `m`, stiffness `k` and normal damping `eta`:
//! `w0 = sqrt(k/m)`, damping ratio `zeta = eta / (2 sqrt(k m))`,
//! `wd = w0 sqrt(1 - zeta^2)`. The overlap obeys `m d'' + eta d' + k d = 0`,
//! so with approach speed `v0`: `d(t) = v0/wd exp(-zeta w0 t) sin(wd t)`.

use core::f64::consts::PI;

/// Damping ratio giving restitution coefficient `e` in (0, 1]:
/// `zeta = -ln e / sqrt(pi^2 + ln^2 e)`.
pub fn damping_ratio_from_restitution(e: f64) -> f64 {
    let l = e.ln();
    -l / (PI * PI + l * l).sqrt()
}

/// Restitution coefficient of an underdamped contact:
/// `e = exp(-pi zeta / sqrt(1 - zeta^2))`.
pub fn restitution_from_damping_ratio(zeta: f64) -> f64 {
    (-PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
}

/// `eta = 2 zeta sqrt(k m)`.
pub fn damping_coefficient(zeta: f64, kn: f64, m_eff: f64) -> f64 {
    2.0 * zeta * (kn * m_eff).sqrt()
}

/// `zeta = eta / (2 sqrt(k m))`.
pub fn damping_ratio(eta: f64, kn: f64, m_eff: f64) -> f64 {
    eta / (2.0 * (kn * m_eff).sqrt())
}

/// `m1 m2 / (m1 + m2)`; a wall is `m2 = infinity`, giving `m1`.
pub fn effective_mass(m1: f64, m2: f64) -> f64 {
    if m2.is_infinite() {
        m1
    } else {
        m1 * m2 / (m1 + m2)
    }
}

/// Duration of a binary contact, `pi / wd`.
pub fn contact_duration(kn: f64, m_eff: f64, zeta: f64) -> f64 {
    PI / ((kn / m_eff).sqrt() * (1.0 - zeta * zeta).sqrt())
}

/// Largest overlap of a binary contact with approach speed `v0`, reached at
/// `t* = atan2(sqrt(1 - zeta^2), zeta) / wd`.
pub fn max_overlap(v0: f64, kn: f64, m_eff: f64, zeta: f64) -> f64 {
    let w0 = (kn / m_eff).sqrt();
    let s = (1.0 - zeta * zeta).sqrt();
    let wd = w0 * s;
    let t = s.atan2(zeta) / wd;
    v0 / wd * (-zeta * w0 * t).exp() * (wd * t).sin()
}

/// Largest stable step of the explicit scheme on one contact:
/// `2/w0 (sqrt(1 + zeta^2) - zeta)`, which is `2 sqrt(m/k)` undamped. This is
/// the central-difference bound with damping (velocity Verlet is the same
/// scheme for positions); damping lowers it. A particle held by z contacts at
/// once sees roughly `z k`, so dense packings need a margin below it, which
/// the default safety factor provides.
pub fn critical_time_step(kn: f64, m_eff: f64, zeta: f64) -> f64 {
    let w0 = (kn / m_eff).sqrt();
    2.0 / w0 * ((1.0 + zeta * zeta).sqrt() - zeta)
}

/// Free fall from rest against quadratic drag, `m dv/dt = m g - alpha v^2`:
/// the distance fallen and the speed after time `t`,
/// `x = (m/alpha) ln cosh(t/tau)` and `v = sqrt(mg/alpha) tanh(t/tau)`, with
/// `tau = sqrt(m/(g alpha))`; the speed tends to the terminal
/// `sqrt(mg/alpha)`.
pub fn free_fall_drag(m: f64, g: f64, alpha: f64, t: f64) -> (f64, f64) {
    let tau = (m / (g * alpha)).sqrt();
    let x = m / alpha * (t / tau).cosh().ln();
    let v = (m * g / alpha).sqrt() * (t / tau).tanh();
    (x, v)
}

/// The restitution coefficient the integrator gives a head-on collision
/// under the linear law at damping ratio `zeta` and step `h / w0`
/// (`w0 = sqrt(k/m)`): one collision run through the kernels' own drift,
/// predicted velocity, [`linear_normal`](crate::force_law::linear_normal)
/// and kick, at unit stiffness, mass and approach speed. The law's
/// [`window`](crate::force_law::window) makes the result the same
/// wherever in a step the contact begins (to about 1e-4); what is left is
/// the scheme's second-order error, which at the automatic step lowers a
/// strongly damped rebound by about 1 % (e = 0.1 at 34 steps a contact).
pub fn stepped_restitution(zeta: f64, h: f64) -> f64 {
    use crate::force_law::{linear_normal, predicted_velocity};
    use crate::integrate::{drift, kick};
    use crate::math::{Vector3, V3};
    let eta = 2.0 * zeta;
    let accel = |depth: f64, v: V3<f64>| {
        let (spring, dashpot) = linear_normal(1.0, eta, depth, v.x(), h);
        V3::<f64>::new(-(spring + dashpot), 0.0, 0.0)
    };
    // The depth is x: touching from x = 0, closing at v > 0.
    let mut x = V3::<f64>::new(-3.5 * h, 0.0, 0.0);
    let mut v = V3::<f64>::new(1.0, 0.0, 0.0);
    let mut a = V3::<f64>::ZERO;
    let steps = (100.0 / h) as u64 + 100;
    for _ in 0..steps {
        x = drift(x, v, a, h);
        let a_new = accel(x.x(), predicted_velocity(v, a, h));
        v = kick(v, a, a_new, h);
        a = a_new;
        if x.x() < -2.0 * h && v.x() < 0.0 {
            break;
        }
    }
    -v.x()
}

/// Below this `w0 dt` the step's error in the rebound is under 2e-4 of e
/// (it is 1.4 % at 0.11, the automatic step's, and falls as the square),
/// and [`stepped_damping_ratio`] leaves the ratio as it is: a collision
/// there would take thousands of steps to run.
pub const STEPPED_MIN_H: f64 = 0.01;

/// The damping ratio at which the integrator's collision at step `h / w0`
/// ([`stepped_restitution`]) rebounds with the restitution coefficient
/// `zeta` gives in continuous time, by bisection; `zeta` itself when that
/// is 0, when `h` is below [`STEPPED_MIN_H`], or when no ratio below 0.999
/// reaches it.
pub fn stepped_damping_ratio(zeta: f64, h: f64) -> f64 {
    if !(zeta > 0.0 && h >= STEPPED_MIN_H && h.is_finite()) {
        return zeta;
    }
    let e = restitution_from_damping_ratio(zeta);
    let (mut lo, mut hi) = (0.0_f64, 0.999_f64);
    if stepped_restitution(hi, h) > e {
        return zeta;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if stepped_restitution(mid, h) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod stepped {
    use super::*;

    #[test]
    fn a_fine_step_rebounds_as_in_continuous_time() {
        for e in [0.1, 0.5, 0.9] {
            let zeta = damping_ratio_from_restitution(e);
            let fine = stepped_restitution(zeta, 2e-3);
            assert!((fine / e - 1.0).abs() < 1e-4, "e = {e}: {fine}");
            let just_above = stepped_damping_ratio(zeta, STEPPED_MIN_H);
            assert!(
                (just_above / zeta - 1.0).abs() < 2e-4,
                "e = {e}: {just_above}"
            );
        }
    }

    #[test]
    fn the_error_left_is_second_order_in_the_step() {
        let zeta = damping_ratio_from_restitution(0.1);
        let err = |h: f64| stepped_restitution(zeta, h) / 0.1 - 1.0;
        let ratio = err(0.1) / err(0.05);
        assert!((ratio - 4.0).abs() < 0.4, "ratio {ratio}");
    }

    #[test]
    fn the_stepped_ratio_gives_the_continuous_rebound() {
        for e in [0.1, 0.3, 0.7] {
            let zeta = damping_ratio_from_restitution(e);
            for h in [0.05, 0.1, 0.2] {
                let z = stepped_damping_ratio(zeta, h);
                assert!((stepped_restitution(z, h) / e - 1.0).abs() < 1e-9);
            }
        }
    }
}
