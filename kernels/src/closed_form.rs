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
