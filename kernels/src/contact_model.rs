//! Contact models with memory, for contacts that hold: the per-contact
//! history state, the Cundall-Strack tangential spring, the Hertz-Mindlin
//! coefficients from elastic moduli, the linear (hooke) law's stiffness
//! convention with history, rolling resistance (`cdt`, `epsd`, `epsd2`),
//! Marshall's twisting spring, and (with `std`) the Rayleigh and Hertz time
//! scales. Conventions are LIGGGHTS' and LAMMPS' (docs/physics.md, "Contact
//! models with history", gives each correspondence); where they differ, the
//! choice is stated at the function.
//!
//! Signs follow `force_law`: `n12` is the unit normal from body 1 to body 2,
//! relative velocities are body 1's minus body 2's (`vel12 = v1 - v2` at the
//! contact point, `omega12 = omega1 - omega2`), and every force or torque
//! returned acts on body 1; body 2 takes its negative.
//!
//! The functions are pure: they take the old history and return the new one,
//! so a contact store can keep [`ContactHistory`] per contact slot and write
//! back what they return. A contact that opens starts again from
//! [`ContactHistory::ZERO`], as in LIGGGHTS and LAMMPS.

use crate::math::{Scalar, Vector3, V3};
use crate::params::ContactParams;

/// Everything one contact remembers between steps.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactHistory<R: Scalar> {
    /// Tangential spring displacement `s` (m), in the tangent plane.
    pub shear: V3<R>,
    /// Spring part of the rolling torque of `epsd`/`epsd2` (N m), as
    /// LIGGGHTS stores it (`r_torque_old`), before the dashpot.
    pub roll: V3<R>,
    /// Twist angle of the twisting spring (rad).
    pub twist: R,
    /// Whom the contact is with (`crate::history::particle_key`,
    /// `crate::history::wall_key`); `crate::history::NO_PARTNER` (0) marks
    /// a free slot. Makes the f32 layout 32 bytes.
    pub partner: u32,
}

impl<R: Scalar> ContactHistory<R> {
    /// The state of a contact that has just closed.
    pub const ZERO: Self = ContactHistory {
        shear: <V3<R> as Vector3<R>>::ZERO,
        roll: <V3<R> as Vector3<R>>::ZERO,
        twist: R::ZERO,
        partner: 0,
    };
}

/// Stiffness and damping of one contact at its current overlap. `kn` is the
/// secant stiffness (`F_el = kn delta`), as LIGGGHTS' `kn` is for Hertz too.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ContactCoefficients<R: Scalar> {
    /// Normal stiffness (N/m).
    pub kn: R,
    /// Tangential spring stiffness (N/m).
    pub kt: R,
    /// Normal damping (N s/m).
    pub gamma_n: R,
    /// Tangential damping (N s/m).
    pub gamma_t: R,
}

/// Normal force magnitude `F_n = kn delta + gamma_n v_n`, with `v_n` the
/// closing speed (`vel12 . n12`). The force on body 1 is `-F_n n12`. Not
/// clamped at zero, as LIGGGHTS without `limitForce`: clamping would raise
/// the restitution above the one the damping was set for.
#[inline(always)]
pub fn normal_force<R: Scalar>(c: &ContactCoefficients<R>, overlap: R, vn: R) -> R {
    c.kn * overlap + c.gamma_n * vn
}

// ---------------------------------------------------------------------------
// Tangential history
// ---------------------------------------------------------------------------

/// Part of `v` normal to the unit vector `n`.
#[inline(always)]
fn tangential_part<R: Scalar>(v: V3<R>, n: V3<R>) -> V3<R> {
    v - n * v.dot(n)
}

/// Turns a tangential displacement stored in an older tangent plane into
/// the plane normal to `n`, keeping its length (LAMMPS `pair granular`
/// `linear_history`; Luding 2008, eq. 17). A displacement that lies along
/// `n` has no direction in the plane and becomes zero.
#[inline(always)]
pub fn rotate_into_plane<R: Scalar>(s: V3<R>, n: V3<R>) -> V3<R> {
    let p = tangential_part::<R>(s, n);
    let p2 = p.length_squared();
    if p2 > R::ZERO {
        p * (s.length_squared() / p2).sqrt()
    } else {
        <V3<R> as Vector3<R>>::ZERO
    }
}

/// What the tangential spring gives for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tangential<R: Scalar> {
    /// Tangential force on body 1.
    pub force: V3<R>,
    /// New spring displacement, to store in [`ContactHistory::shear`].
    pub shear: V3<R>,
    /// Whether the Coulomb cap was reached (the contact slid this step).
    pub sliding: bool,
}

/// Cundall-Strack tangential spring with Coulomb cap. The old displacement
/// is turned into the current tangent plane ([`rotate_into_plane`]), then
/// grown by `v_t dt`; the trial force is `-kt s - gamma_t v_t`. If it
/// exceeds `mu |F_n|` it is scaled down to that, and `s` is reset to what
/// gives the capped force with the same damping, `s = -(F + gamma_t v_t)/kt`
/// (LAMMPS `gran/hooke/history` and `pair granular`). So the force never
/// exceeds `mu |F_n|`, and the stored spring is the one that, with the
/// damping, gives the force actually applied. LIGGGHTS `tangential_model history` instead caps the elastic part
/// alone and drops the damping while sliding (docs/physics.md).
///
/// `vt` is the relative tangential velocity at the contact (any part along
/// `n12` is ignored); `kt` must be positive for a reset to be kept.
#[inline(always)]
pub fn tangential_force<R: Scalar>(
    shear_old: V3<R>,
    n12: V3<R>,
    vt: V3<R>,
    dt: R,
    c: &ContactCoefficients<R>,
    mu: R,
    fn_mag: R,
) -> Tangential<R> {
    tangential_force_slip(shear_old, n12, vt, vt * dt, c, mu, fn_mag)
}

/// [`tangential_force`] with the spring grown by `slip`, the contact
/// points' relative displacement over the step (its part along `n12`
/// ignored), where the dashpot reads the velocity `vt`. An integrator
/// whose positions advance by `(v + a dt/2) dt` must grow the spring by
/// the same, not by `dt` times a velocity predicted at the step's end: the
/// difference, `a dt^2 / 2` a step, feeds the spring's own oscillation and
/// lowers its stability limit (a settling bed at 5 steps per contact never
/// came to rest that way, where LIGGGHTS' did).
#[inline(always)]
pub fn tangential_force_slip<R: Scalar>(
    shear_old: V3<R>,
    n12: V3<R>,
    vt: V3<R>,
    slip: V3<R>,
    c: &ContactCoefficients<R>,
    mu: R,
    fn_mag: R,
) -> Tangential<R> {
    let vt = tangential_part::<R>(vt, n12);
    let shear = rotate_into_plane::<R>(shear_old, n12) + tangential_part::<R>(slip, n12);
    let damping = vt * c.gamma_t;
    let trial = <V3<R> as Vector3<R>>::ZERO - shear * c.kt - damping;
    let limit = mu * fn_mag.abs();
    let t2 = trial.length_squared();
    if t2 <= limit * limit {
        return Tangential {
            force: trial,
            shear,
            sliding: false,
        };
    }
    let force = trial * (limit / t2.sqrt());
    let shear = if c.kt > R::ZERO {
        (force + damping) / (-c.kt)
    } else {
        <V3<R> as Vector3<R>>::ZERO
    };
    Tangential {
        force,
        shear,
        sliding: true,
    }
}

// ---------------------------------------------------------------------------
// Normal laws: Hertz-Mindlin and hooke with history
// ---------------------------------------------------------------------------

/// Young's modulus (Pa) and Poisson's ratio of one material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticMaterial<R: Scalar> {
    pub youngs: R,
    pub poisson: R,
}

/// `Y* = 1 / ((1 - nu1^2)/Y1 + (1 - nu2^2)/Y2)`; a rigid body is `Y = inf`.
#[inline(always)]
pub fn effective_youngs<R: Scalar>(a: ElasticMaterial<R>, b: ElasticMaterial<R>) -> R {
    let c = |m: ElasticMaterial<R>| (R::ONE - m.poisson * m.poisson) / m.youngs;
    R::ONE / (c(a) + c(b))
}

/// `G* = 1 / (2(2 - nu1)(1 + nu1)/Y1 + 2(2 - nu2)(1 + nu2)/Y2)`, which is
/// `1 / ((2 - nu1)/G1 + (2 - nu2)/G2)` with `G = Y / (2(1 + nu))`.
#[inline(always)]
pub fn effective_shear<R: Scalar>(a: ElasticMaterial<R>, b: ElasticMaterial<R>) -> R {
    let c = |m: ElasticMaterial<R>| R::TWO * (R::TWO - m.poisson) * (R::ONE + m.poisson) / m.youngs;
    R::ONE / (c(a) + c(b))
}

/// `1 / (1/a + 1/b)`: the effective radius `R* = r1 r2 / (r1 + r2)`, which
/// LIGGGHTS also takes as the rolling radius. A wall is `b = inf`, giving `a`.
#[inline(always)]
pub fn harmonic<R: Scalar>(a: R, b: R) -> R {
    R::ONE / (R::ONE / a + R::ONE / b)
}

/// The Hertz-Mindlin properties of one contact pair, resolved on the host.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HertzPair<R: Scalar> {
    /// Effective Young's modulus Y* (Pa), [`effective_youngs`].
    pub y_eff: R,
    /// Effective shear modulus G* (Pa), [`effective_shear`].
    pub g_eff: R,
    /// Effective radius R* (m), [`harmonic`] of the radii.
    pub r_eff: R,
    /// Effective mass m* (kg), `closed_form::effective_mass`.
    pub m_eff: R,
    /// `-beta` of LIGGGHTS, `-ln e / sqrt(ln^2 e + pi^2)`: the damping ratio
    /// `closed_form::damping_ratio_from_restitution` gives for `e`.
    pub zeta: R,
}

impl<R: Scalar> HertzPair<R> {
    pub fn new(a: ElasticMaterial<R>, b: ElasticMaterial<R>, r_eff: R, m_eff: R, zeta: R) -> Self {
        HertzPair {
            y_eff: effective_youngs(a, b),
            g_eff: effective_shear(a, b),
            r_eff,
            m_eff,
            zeta,
        }
    }
}

/// `sqrt(5/6)`, LIGGGHTS' factor between the linear damping ratio and the
/// Hertz one.
const SQRT_FIVE_SIXTHS: f64 = 0.912_870_929_175_276_9;

/// Radius of a Hertz contact circle, `a = sqrt(R* delta)`.
#[inline(always)]
pub fn hertz_contact_radius<R: Scalar>(r_eff: R, overlap: R) -> R {
    (r_eff * overlap.max(R::ZERO)).sqrt()
}

/// LIGGGHTS `normal_model hertz` with `tangential_damping on`:
/// `kn = 4/3 Y* a`, `kt = S_t = 8 G* a`, `S_n = 2 Y* a` (the tangent normal
/// stiffness `dF/d delta`), `gamma_n = 2 sqrt(5/6) zeta sqrt(S_n m*)`,
/// `gamma_t = 2 sqrt(5/6) zeta sqrt(S_t m*)`, with `a = sqrt(R* delta)`.
/// A negative overlap is taken as zero.
#[inline(always)]
pub fn hertz_mindlin<R: Scalar>(p: &HertzPair<R>, overlap: R) -> ContactCoefficients<R> {
    let a = hertz_contact_radius(p.r_eff, overlap);
    let sn = R::TWO * p.y_eff * a;
    let kt = R::lit(8.0) * p.g_eff * a;
    let d = R::TWO * R::lit(SQRT_FIVE_SIXTHS) * p.zeta;
    ContactCoefficients {
        kn: R::lit(4.0 / 3.0) * p.y_eff * a,
        kt,
        gamma_n: d * (sn * p.m_eff).sqrt(),
        gamma_t: d * (kt * p.m_eff).sqrt(),
    }
}

/// `kt / kn` of LAMMPS `gran/hooke/history` when `Kt` is NULL, blaze's
/// default: a solid sphere's tangential mode then has the normal period.
pub const KT_OVER_KN_LAMMPS: f64 = 2.0 / 7.0;
/// `kt / kn` of LIGGGHTS `normal_model hooke` (2/7 only with `ktToKnUser on`).
pub const KT_OVER_KN_LIGGGHTS: f64 = 1.0;
/// `gamma_t / gamma_n` of LAMMPS `gran/hooke/history` when `gamma_t` is
/// NULL, blaze's default.
pub const GAMMAT_OVER_GAMMAN_LAMMPS: f64 = 0.5;
/// `gamma_t / gamma_n` of LIGGGHTS `normal_model hooke`.
pub const GAMMAT_OVER_GAMMAN_LIGGGHTS: f64 = 1.0;

/// The linear law with a tangential spring: `kn` and `gamma_n` are the
/// pair's `K_N` and `eta`; `kt` and `gamma_t` are the given fractions of
/// them (see the `KT_OVER_KN_*` and `GAMMAT_OVER_GAMMAN_*` conventions).
#[inline(always)]
pub fn hooke_with_history<R: Scalar>(
    p: &ContactParams<R>,
    kt_over_kn: R,
    gammat_over_gamman: R,
) -> ContactCoefficients<R> {
    ContactCoefficients {
        kn: p.kn,
        kt: kt_over_kn * p.kn,
        gamma_n: p.eta,
        gamma_t: gammat_over_gamman * p.eta,
    }
}

// ---------------------------------------------------------------------------
// Rolling resistance
// ---------------------------------------------------------------------------

/// LIGGGHTS `rolling_model cdt` (constant directional torque): the torque
/// `mu_r F_el R_r` against the relative spin `omega12`, then with its part
/// along `n12` removed (`torsionTorque off`). `F_el = kn delta` is the
/// elastic normal force alone, as LIGGGHTS takes it, and `R_r` the rolling
/// radius ([`harmonic`] of the radii). No spin, no torque.
#[inline(always)]
pub fn rolling_cdt<R: Scalar>(
    omega12: V3<R>,
    n12: V3<R>,
    f_elastic: R,
    mu_r: R,
    r_roll: R,
) -> V3<R> {
    let w = omega12.length();
    if w <= R::ZERO {
        return <V3<R> as Vector3<R>>::ZERO;
    }
    tangential_part::<R>(omega12 * (-mu_r * f_elastic * r_roll / w), n12)
}

/// The rolling spring of `epsd` or `epsd2` for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollingSpring<R: Scalar> {
    /// Rolling stiffness k_r (N m/rad).
    pub kr: R,
    /// Largest spring torque, `mu_r R_r |F_n|` (N m).
    pub torque_max: R,
    /// Rolling dashpot (N m s/rad), acting only below the cap; 0 for `epsd2`.
    pub damping: R,
}

/// LIGGGHTS `rolling_model epsd2`: `k_r = kt R_r^2` with the contact's
/// tangential stiffness, no dashpot, cap `mu_r R_r |F_n|` (Iwashita & Oda's
/// form as LIGGGHTS has it).
#[inline(always)]
pub fn epsd2_spring<R: Scalar>(kt: R, mu_r: R, r_roll: R, fn_mag: R) -> RollingSpring<R> {
    RollingSpring {
        kr: kt * r_roll * r_roll,
        torque_max: mu_r * r_roll * fn_mag.abs(),
        damping: R::ZERO,
    }
}

/// LIGGGHTS `rolling_model epsd` (Ai et al. 2011): `k_r = 2.25 kn mu_r^2 R_r^2`,
/// dashpot `eta_r 2 sqrt(I_r k_r)` with `I_r` from [`epsd_rolling_inertia`],
/// cap `mu_r R_r |F_n|`.
#[inline(always)]
pub fn epsd_spring<R: Scalar>(
    kn: R,
    mu_r: R,
    r_roll: R,
    fn_mag: R,
    eta_r: R,
    inertia_r: R,
) -> RollingSpring<R> {
    let kr = R::lit(2.25) * kn * mu_r * mu_r * r_roll * r_roll;
    RollingSpring {
        kr,
        torque_max: mu_r * r_roll * fn_mag.abs(),
        damping: eta_r * R::TWO * (inertia_r * kr).sqrt(),
    }
}

/// LIGGGHTS' moment of inertia for the `epsd` dashpot (3D), each sphere's
/// about its contact point: `1.4 (m1 r1^2)(m2 r2^2) / (m1 r1^2 + m2 r2^2)`;
/// a wall (`m2 = inf`) gives `1.4 m1 r1^2`.
#[inline(always)]
pub fn epsd_rolling_inertia<R: Scalar>(m1: R, r1: R, m2: R, r2: R) -> R {
    R::lit(1.4) * harmonic(m1 * r1 * r1, m2 * r2 * r2)
}

/// What a rolling spring gives for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rolling<R: Scalar> {
    /// Rolling torque on body 1.
    pub torque: V3<R>,
    /// New spring torque, to store in [`ContactHistory::roll`].
    pub spring: V3<R>,
}

/// The incremental rolling spring of `epsd`/`epsd2`: `M = M_old + k_r w_t dt`
/// with `w_t` the part of `omega12` normal to `n12`, scaled down to
/// `torque_max` if it exceeds it (and then no dashpot), else plus the
/// dashpot `damping w_t`. The torque on body 1 is `-M`. As in LIGGGHTS the
/// stored torque is not turned with the contact normal.
#[inline(always)]
pub fn rolling_spring_torque<R: Scalar>(
    spring_old: V3<R>,
    omega12: V3<R>,
    n12: V3<R>,
    dt: R,
    s: &RollingSpring<R>,
) -> Rolling<R> {
    let wt = tangential_part::<R>(omega12, n12);
    let m = spring_old + wt * (s.kr * dt);
    let m2 = m.length_squared();
    if m2 > s.torque_max * s.torque_max {
        let spring = m * (s.torque_max / m2.sqrt());
        return Rolling {
            torque: spring * (-R::ONE),
            spring,
        };
    }
    Rolling {
        torque: (m + wt * s.damping) * (-R::ONE),
        spring: m,
    }
}

// ---------------------------------------------------------------------------
// Twisting
// ---------------------------------------------------------------------------

/// A twisting spring-dashpot-slider about the contact normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwistSpring<R: Scalar> {
    /// Twist stiffness (N m/rad).
    pub k: R,
    /// Twist damping (N m s/rad).
    pub damping: R,
    /// Largest twisting torque (N m).
    pub torque_max: R,
}

/// Marshall (2009)'s twisting coefficients, as LAMMPS `twisting marshall`
/// derives them from the tangential model: a uniform tangential stiffness
/// and damping over the contact circle of radius `a` give `k = kt a^2 / 2`
/// and `damping = gamma_t a^2 / 2`; a uniform pressure sliding everywhere
/// gives the cap `2/3 mu a |F_n|`. `kt` is in N/m (for Hertz-Mindlin,
/// `8 G* a`).
#[inline(always)]
pub fn marshall_twist<R: Scalar>(kt: R, gamma_t: R, mu: R, a: R, fn_mag: R) -> TwistSpring<R> {
    let a2 = a * a;
    TwistSpring {
        k: R::HALF * kt * a2,
        damping: R::HALF * gamma_t * a2,
        torque_max: R::lit(2.0 / 3.0) * mu * a * fn_mag.abs(),
    }
}

/// A polyhedron patch's twisting spring-dashpot-slider, as each of its
/// points resisting its own slip with its share of the tangential law
/// would give it about the resultant: stiffness `kt J` and damping
/// `gamma J`, `J = 2 spread2` the points' polar moment
/// ([`ContactGeom::spread2`](crate::force_law::ContactGeom)), within the
/// Coulomb bound `mu fn_mag sqrt(J)`. That bound is the points' own, `mu
/// sum f_i |r_i|`, where they lie at one distance from the resultant (a
/// regular face or an edge pressed evenly), and above it otherwise
/// (Jensen). The tangential force acts at the resultant's point alone,
/// where a spin slides nothing; without this a face spun on a face for
/// ever. `kt = 0` (the history-free law) leaves the dashpot and the
/// slider.
#[inline(always)]
pub fn patch_twist<R: Scalar>(kt: R, gamma: R, mu: R, spread2: R, fn_mag: R) -> TwistSpring<R> {
    let j = spread2 + spread2;
    TwistSpring {
        k: kt * j,
        damping: gamma * j,
        torque_max: mu * fn_mag.max(R::ZERO) * j.sqrt(),
    }
}

/// What the twisting spring gives for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Twisting<R: Scalar> {
    /// Twisting torque on body 1 (along `n12`).
    pub torque: V3<R>,
    /// New twist angle, to store in [`ContactHistory::twist`].
    pub twist: R,
}

/// The twisting spring (LAMMPS `twisting marshall` and `sds`): the twist
/// angle grows by `(omega12 . n12) dt`, the trial torque is
/// `-k phi - damping w_n`, capped at `torque_max` with `phi` reset to give
/// the capped torque, as [`tangential_force`] does. LAMMPS takes the capped
/// torque's sign from the twist rate; here it is the trial torque's, which
/// is the same whenever the contact slides, and keeps `phi` consistent.
#[inline(always)]
pub fn twisting_torque<R: Scalar>(
    twist_old: R,
    omega12: V3<R>,
    n12: V3<R>,
    dt: R,
    s: &TwistSpring<R>,
) -> Twisting<R> {
    let wn = omega12.dot(n12);
    let twist = twist_old + wn * dt;
    let trial = -(s.k * twist) - s.damping * wn;
    if trial.abs() <= s.torque_max {
        return Twisting {
            torque: n12 * trial,
            twist,
        };
    }
    let m = if trial > R::ZERO {
        s.torque_max
    } else {
        -s.torque_max
    };
    let twist = if s.k > R::ZERO {
        -(m + s.damping * wn) / s.k
    } else {
        R::ZERO
    };
    Twisting {
        torque: n12 * m,
        twist,
    }
}

macro_rules! pod_f32 {
    ($($t:ident),*) => {$(
        // SAFETY: every field is a 4-byte f32 or u32, or a glam Vec3 (3 x
        // f32, align 4), under repr(C): no padding, and any bit pattern is valid.
        unsafe impl bytemuck::Zeroable for $t<f32> {}
        unsafe impl bytemuck::Pod for $t<f32> {}
    )*};
}
pod_f32!(ContactHistory, HertzPair);

const _: () = {
    assert!(core::mem::size_of::<ContactHistory<f32>>() == 32);
    assert!(core::mem::size_of::<HertzPair<f32>>() == 20);
};

/// Time scales of Hertz contacts, in f64 for scene setup and as test
/// oracles. Host-only: they need `powf`.
#[cfg(feature = "std")]
pub mod time_scales {
    use super::{ElasticMaterial, HertzPair, SQRT_FIVE_SIXTHS};
    use crate::closed_form::critical_time_step;
    use core::f64::consts::PI;

    /// `int_0^1 dx / sqrt(1 - x^(5/2)) = (2/5) B(2/5, 1/2)`: the half
    /// duration of an elastic Hertz impact in units of `delta_max / v`.
    pub const HERTZ_HALF_DURATION: f64 = 1.471_637_592_162_352_3;

    /// Largest overlap of an elastic Hertz impact at approach speed `v`,
    /// from `m* v^2 / 2 = 8/15 Y* sqrt(R*) delta^(5/2)`:
    /// `delta_max = (15 m* v^2 / (16 Y* sqrt(R*)))^(2/5)`.
    pub fn hertz_max_overlap(v: f64, p: &HertzPair<f64>) -> f64 {
        (15.0 * p.m_eff * v * v / (16.0 * p.y_eff * p.r_eff.sqrt())).powf(0.4)
    }

    /// Duration of an elastic Hertz impact, `2 HERTZ_HALF_DURATION delta_max / v`,
    /// which is `2.868 (m*^2 / (R* Y*^2 v))^(1/5)` (LIGGGHTS' `fix
    /// check/timestep/gran` rounds the factor to 2.87).
    pub fn hertz_contact_duration(v: f64, p: &HertzPair<f64>) -> f64 {
        2.0 * HERTZ_HALF_DURATION * hertz_max_overlap(v, p) / v
    }

    /// Rayleigh time of a sphere, `pi r sqrt(rho / G) / (0.1631 nu + 0.8766)`
    /// with `G = Y / (2(1 + nu))`: the time a Rayleigh wave takes over half
    /// the circumference, the denominator a fit of the Rayleigh wave speed
    /// over the shear wave speed (LIGGGHTS `fix check/timestep/gran`).
    pub fn rayleigh_time(radius: f64, density: f64, m: ElasticMaterial<f64>) -> f64 {
        let g = m.youngs / (2.0 * (1.0 + m.poisson));
        PI * radius * (density / g).sqrt() / (0.1631 * m.poisson + 0.8766)
    }

    /// Largest stable step of the explicit scheme on one Hertz contact hit
    /// at speed up to `v_max`: the linear bound with the stiffest tangent
    /// stiffness it reaches, `S_n = 2 Y* sqrt(R* delta_max)`, and the damping
    /// ratio the Hertz dashpot has against it, `sqrt(5/6) zeta`.
    pub fn hertz_critical_time_step(v_max: f64, p: &HertzPair<f64>) -> f64 {
        let sn = 2.0 * p.y_eff * (p.r_eff * hertz_max_overlap(v_max, p)).sqrt();
        critical_time_step(sn, p.m_eff, SQRT_FIVE_SIXTHS * p.zeta)
    }

    /// LIGGGHTS `normal_model hooke`'s stiffness from a characteristic
    /// velocity: `kn = 16/15 sqrt(R*) Y* (15 m* v_c^2 / (16 sqrt(R*) Y*))^(1/5)`,
    /// the linear spring whose largest overlap at `v_c` is Hertz's.
    pub fn liggghts_hooke_kn(v_char: f64, p: &HertzPair<f64>) -> f64 {
        let c = p.r_eff.sqrt() * p.y_eff;
        16.0 / 15.0 * c * (15.0 * p.m_eff * v_char * v_char / (16.0 * c)).powf(0.2)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::time_scales::*;
    use super::*;
    use crate::closed_form::{damping_ratio_from_restitution, effective_mass, max_overlap};
    use core::f64::consts::PI;
    use glam::DVec3;
    use std::eprintln;

    const STEEL: ElasticMaterial<f64> = ElasticMaterial {
        youngs: 2.0e11,
        poisson: 0.3,
    };
    const GLASS: ElasticMaterial<f64> = ElasticMaterial {
        youngs: 6.3e10,
        poisson: 0.24,
    };

    fn sphere_mass(r: f64) -> f64 {
        4.0 / 3.0 * PI * r * r * r * 7800.0
    }

    /// Steel sphere of radius `r1` against a glass one of radius `r2`.
    fn pair(r1: f64, r2: f64, e: f64) -> HertzPair<f64> {
        let m = effective_mass(sphere_mass(r1), sphere_mass(r2));
        let zeta = damping_ratio_from_restitution(e);
        HertzPair::new(STEEL, GLASS, harmonic(r1, r2), m, zeta)
    }

    fn coeffs(kt: f64, gamma_t: f64) -> ContactCoefficients<f64> {
        ContactCoefficients {
            kn: 0.0,
            kt,
            gamma_n: 0.0,
            gamma_t,
        }
    }

    fn unit(v: DVec3) -> DVec3 {
        v / v.length()
    }

    /// Outcome of one simulated binary impact.
    struct Impact {
        duration: f64,
        max_overlap: f64,
        restitution: f64,
    }

    /// Force on body 1 along `n = x` at overlap `d` and closing speed `vn`.
    fn hertz_force(p: &HertzPair<f64>, d: f64, vn: f64) -> f64 {
        -normal_force(&hertz_mindlin(p, d), d, vn)
    }

    /// Head-on impact of two spheres touching at t = 0 with closing speed
    /// `v`, by velocity Verlet with the damping at the predicted velocity
    /// (as blaze integrates); the overlap is `x1 - x2` along x.
    fn hertz_impact(p: &HertzPair<f64>, m1: f64, m2: f64, v: f64) -> Impact {
        let dt = hertz_contact_duration(v, p) / 20_000.0;
        let (mut x, mut v1, mut v2) = (0.0_f64, v * m2 / (m1 + m2), -v * m1 / (m1 + m2));
        let (mut f, mut t, mut dmax) = (0.0, 0.0, 0.0_f64);
        loop {
            let x_new = x + (v1 - v2) * dt + f * (1.0 / m1 + 1.0 / m2) * dt * dt / 2.0;
            if x_new < 0.0 {
                let duration = t + dt * x / (x - x_new);
                return Impact {
                    duration,
                    max_overlap: dmax,
                    restitution: (v2 - v1) / v,
                };
            }
            x = x_new;
            let vn = (v1 + f / m1 * dt) - (v2 - f / m2 * dt);
            let f_new = hertz_force(p, x, vn);
            v1 += (f + f_new) / (2.0 * m1) * dt;
            v2 -= (f + f_new) / (2.0 * m2) * dt;
            (f, t, dmax) = (f_new, t + dt, dmax.max(x));
        }
    }

    #[test]
    fn hertz_impact_matches_duration_and_overlap() {
        let (r1, r2) = (5e-3, 3e-3);
        let p = pair(r1, r2, 1.0);
        for v in [0.1, 1.0, 10.0] {
            let hit = hertz_impact(&p, sphere_mass(r1), sphere_mass(r2), v);
            let (tc, dm) = (hertz_contact_duration(v, &p), hertz_max_overlap(v, &p));
            eprintln!(
                "v {v}: t_c {:.6e} / {tc:.6e}, d_max {:.6e} / {dm:.6e}, e {:.7}",
                hit.duration, hit.max_overlap, hit.restitution
            );
            assert!((hit.duration / tc - 1.0).abs() < 1e-4);
            assert!((hit.max_overlap / dm - 1.0).abs() < 1e-5);
            assert!((hit.restitution - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn hertz_damping_gives_the_requested_restitution() {
        let (r1, r2) = (5e-3, 3e-3);
        for e in [0.3, 0.6, 0.9] {
            let p = pair(r1, r2, e);
            for v in [0.1, 1.0, 10.0] {
                let hit = hertz_impact(&p, sphere_mass(r1), sphere_mass(r2), v);
                eprintln!("e {e}, v {v}: measured {:.7}", hit.restitution);
                assert!((hit.restitution / e - 1.0).abs() < 5e-3);
            }
        }
    }

    #[test]
    fn hertz_duration_factor_matches_liggghts_estimate() {
        // LIGGGHTS estimates t_c = 2.87 (m*^2 / (R* Y*^2 v))^(1/5), rounded.
        let p = pair(4e-3, 2e-3, 1.0);
        let v = 2.0;
        let scale = (p.m_eff * p.m_eff / (p.r_eff * p.y_eff * p.y_eff * v)).powf(0.2);
        assert!((hertz_contact_duration(v, &p) / scale - 2.87).abs() < 5e-3);
    }

    #[test]
    fn mindlin_over_hertz_tangent_stiffness_is_mindlins_ratio() {
        // Identical materials: Y* = Y / (2(1 - nu^2)) and k_t / (dF_n/d delta)
        // = 2(1 - nu)/(2 - nu) (Mindlin 1949).
        for nu in [0.2, 0.3, 0.45] {
            let m = ElasticMaterial {
                youngs: 7.0e10,
                poisson: nu,
            };
            let p = HertzPair::new(m, m, 2e-3, 1e-4, 0.0);
            assert!((p.y_eff * 2.0 * (1.0 - nu * nu) / m.youngs - 1.0).abs() < 1e-12);
            let (d, h) = (1e-6, 1e-9);
            let force = |d: f64| normal_force(&hertz_mindlin(&p, d), d, 0.0);
            let sn = (force(d + h) - force(d - h)) / (2.0 * h);
            let ratio = hertz_mindlin(&p, d).kt / sn;
            assert!((ratio / (2.0 * (1.0 - nu) / (2.0 - nu)) - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn rigid_wall_takes_the_sphere_modulus_alone() {
        let wall = ElasticMaterial {
            youngs: f64::INFINITY,
            poisson: 0.0,
        };
        let y = effective_youngs(STEEL, wall);
        assert!((y * (1.0 - 0.09) / STEEL.youngs - 1.0).abs() < 1e-12);
        assert_eq!(harmonic(3e-3, f64::INFINITY), 3e-3);
    }

    #[test]
    fn liggghts_hooke_stiffness_matches_hertz_overlap_at_its_velocity() {
        let p = pair(4e-3, 4e-3, 1.0);
        for v in [0.5, 3.0] {
            let kn = liggghts_hooke_kn(v, &p);
            let linear = max_overlap(v, kn, p.m_eff, 0.0);
            assert!((linear / hertz_max_overlap(v, &p) - 1.0).abs() < 1e-12);
        }
    }

    /// Rayleigh wave speed over shear wave speed, by bisection of the
    /// Rayleigh equation `(2 - x^2)^2 = 4 sqrt(1 - x^2) sqrt(1 - k x^2)`,
    /// `k = c_s^2 / c_p^2 = (1 - 2 nu) / (2 (1 - nu))`.
    fn rayleigh_speed_ratio(nu: f64) -> f64 {
        let k = (1.0 - 2.0 * nu) / (2.0 * (1.0 - nu));
        let f =
            |x: f64| (2.0 - x * x).powi(2) - 4.0 * (1.0 - x * x).sqrt() * (1.0 - k * x * x).sqrt();
        let (mut lo, mut hi) = (0.5, 0.999_999);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if f(mid) * f(lo) > 0.0 {
                lo = mid
            } else {
                hi = mid
            }
        }
        lo
    }

    #[test]
    fn rayleigh_time_matches_the_rayleigh_wave() {
        for nu in [0.1, 0.3, 0.45] {
            let m = ElasticMaterial {
                youngs: 1.0e9,
                poisson: nu,
            };
            let (r, rho) = (1e-3, 2500.0);
            let c_s = (m.youngs / (2.0 * (1.0 + nu)) / rho).sqrt();
            let exact = PI * r / (rayleigh_speed_ratio(nu) * c_s);
            assert!((rayleigh_time(r, rho, m) / exact - 1.0).abs() < 5e-3);
        }
    }

    /// A spread of directions, none special.
    fn directions() -> [DVec3; 5] {
        [
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.3, -0.8, 0.5),
            DVec3::new(-0.2, 0.1, 0.97),
            DVec3::new(0.6, 0.6, -0.5),
            DVec3::new(-0.9, 0.3, 0.1),
        ]
    }

    #[test]
    fn rotated_displacement_keeps_its_length_in_the_new_plane() {
        for s in directions() {
            for n in directions().map(unit) {
                if s.cross(n).length() < 1e-3 * s.length() {
                    continue;
                }
                let r = rotate_into_plane::<f64>(s * 1e-4, n);
                assert!((r.length() / (s.length() * 1e-4) - 1.0).abs() < 1e-12);
                assert!(r.dot(n).abs() < 1e-12 * r.length());
                let projected = s - n * s.dot(n);
                assert!(r.cross(projected).length() < 1e-12 * r.length() * projected.length());
                assert!(r.dot(projected) > 0.0);
            }
        }
    }

    #[test]
    fn tangential_force_never_exceeds_coulomb() {
        let n = unit(DVec3::new(0.2, -0.3, 0.9));
        let (mu, fn_mag, dt) = (0.4, 3.0, 1e-5);
        for s in directions() {
            for v in directions() {
                for (kt, gamma) in [(1e4, 0.0), (1e4, 50.0), (1e5, 400.0)] {
                    let c = coeffs(kt, gamma);
                    let t = tangential_force(s * 1e-4, n, v * 0.3, dt, &c, mu, fn_mag);
                    assert!(t.force.length() <= mu * fn_mag * (1.0 + 1e-12));
                    assert!(t.force.dot(n).abs() < 1e-12 * mu * fn_mag);
                    let vt = v * 0.3 - n * (v * 0.3).dot(n);
                    let rebuilt = -(t.shear * kt) - vt * gamma;
                    assert!((rebuilt - t.force).length() < 1e-9 * mu * fn_mag);
                    if t.sliding {
                        assert!((t.force.length() / (mu * fn_mag) - 1.0).abs() < 1e-12);
                    }
                }
            }
        }
    }

    #[test]
    fn sticking_contact_returns_the_elastic_force() {
        let n = DVec3::Z;
        // Loaded to kt |v| steps dt = 0.8 mu F_n, below the cap.
        let (kt, mu, fn_mag, dt) = (2e3, 0.5, 5.0, 1e-5);
        let v = DVec3::new(0.3, -0.4, 0.0);
        let mut s = DVec3::ZERO;
        let steps = 200;
        for _ in 0..steps {
            let t = tangential_force(s, n, v, dt, &coeffs(kt, 0.0), mu, fn_mag);
            assert!(!t.sliding);
            s = t.shear;
        }
        let expect = v * (steps as f64 * dt);
        assert!((s - expect).length() < 1e-12 * expect.length());
        let t = tangential_force(s, n, DVec3::ZERO, dt, &coeffs(kt, 7.0), mu, fn_mag);
        assert!((t.force + expect * kt).length() < 1e-9 * kt * expect.length());
    }

    #[test]
    fn a_slid_contact_unloads_elastically_from_the_cap() {
        let n = DVec3::Z;
        let (kt, mu, fn_mag, dt) = (2e4, 0.5, 10.0, 1e-5);
        let cap = mu * fn_mag;
        let c = coeffs(kt, 0.0);
        let mut s = DVec3::ZERO;
        for _ in 0..2000 {
            s = tangential_force(s, n, DVec3::X, dt, &c, mu, fn_mag).shear;
        }
        assert!((s.length() * kt / cap - 1.0).abs() < 1e-12);
        let back = tangential_force(s, n, -DVec3::X, dt, &c, mu, fn_mag);
        assert!(!back.sliding);
        assert!((back.force.x - (-cap + kt * dt)).abs() < 1e-9 * cap);
    }

    #[test]
    fn f32_tangential_force_respects_the_cap() {
        let n = glam::Vec3::Z;
        let c = ContactCoefficients::<f32> {
            kn: 0.0,
            kt: 1e5,
            gamma_n: 0.0,
            gamma_t: 30.0,
        };
        let t = tangential_force(
            glam::Vec3::new(1e-3, 2e-3, 0.0),
            n,
            glam::Vec3::X,
            1e-5,
            &c,
            0.3,
            2.0,
        );
        assert!(t.sliding);
        assert!((t.force.length() / 0.6 - 1.0).abs() < 1e-6);
    }

    /// Period of the tangential oscillation of a sphere (mass `m`, moment
    /// of inertia `inertia`, radius `r`) held on a plane by `load`, measured
    /// from the upward zero crossings of the spring displacement.
    fn tangential_period(
        m: f64,
        inertia: f64,
        r: f64,
        c: &ContactCoefficients<f64>,
        load: f64,
    ) -> f64 {
        let n = -DVec3::Z; // sphere towards plane
        let arm = n * r;
        let w = (c.kt * (1.0 / m + r * r / inertia)).sqrt();
        let dt = 2.0 * PI / w / 2000.0;
        let (mut v, mut omega, mut s) = (
            DVec3::X * (0.01 * 0.5 * load * w / c.kt),
            DVec3::ZERO,
            DVec3::ZERO,
        );
        let mut crossings = std::vec::Vec::new();
        for k in 0..20_000 {
            let t = tangential_force(s, n, v + omega.cross(arm), dt, c, 0.5, load);
            assert!(!t.sliding);
            if s.x < 0.0 && t.shear.x >= 0.0 {
                crossings.push((k as f64 + s.x / (s.x - t.shear.x)) * dt);
            }
            s = t.shear;
            v += t.force / m * dt;
            omega += arm.cross(t.force) / inertia * dt;
        }
        (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
    }

    #[test]
    fn tangential_oscillation_has_the_spring_and_rotation_frequency() {
        let (r, load) = (4e-3, 2.0);
        let p = HertzPair::new(STEEL, STEEL, r, sphere_mass(r), 0.0);
        let overlap = (3.0 * load / (4.0 * p.y_eff * r.sqrt())).powf(2.0 / 3.0);
        let c = hertz_mindlin(&p, overlap);
        assert!((normal_force(&c, overlap, 0.0) / load - 1.0).abs() < 1e-12);
        let m = sphere_mass(r);
        for inertia in [0.4 * m * r * r, 2.0 / 3.0 * m * r * r] {
            let expect = 2.0 * PI / (c.kt * (1.0 / m + r * r / inertia)).sqrt();
            let measured = tangential_period(m, inertia, r, &c, load);
            eprintln!("tangential period {measured:.6e} / {expect:.6e}");
            assert!((measured / expect - 1.0).abs() < 1e-4);
        }
    }

    /// A sphere rolling in +x on a fixed plane below it, held by `load`,
    /// with the tangential spring at its contact and the `cdt` torque.
    /// Returns (t, x, v_x) each step.
    fn roll_with_cdt(
        m: f64,
        r: f64,
        c: &ContactCoefficients<f64>,
        load: f64,
        mu_r: f64,
        v0: f64,
        t_end: f64,
    ) -> std::vec::Vec<[f64; 3]> {
        let n = -DVec3::Z;
        let (arm, inertia) = (n * r, 0.4 * m * r * r);
        let dt = 2.0 * PI / (c.kt * 3.5 / m).sqrt() / 100.0;
        let (mut x, mut v, mut omega, mut s) =
            (0.0, DVec3::X * v0, DVec3::Y * (v0 / r), DVec3::ZERO);
        let mut out = std::vec::Vec::new();
        for k in 0..(t_end / dt) as usize {
            let t = tangential_force(s, n, v + omega.cross(arm), dt, c, 0.5, load);
            assert!(!t.sliding);
            let torque = rolling_cdt(omega, n, load, mu_r, harmonic(r, f64::INFINITY));
            s = t.shear;
            v += t.force / m * dt;
            omega += (arm.cross(t.force) + torque) / inertia * dt;
            x += v.x * dt;
            out.push([(k + 1) as f64 * dt, x, v.x]);
        }
        out
    }

    #[test]
    fn cdt_rolling_decelerates_at_five_sevenths_mu_r_g_and_stops() {
        let (r, g, mu_r, v0) = (5e-3, 9.81, 0.1, 0.1);
        let m = sphere_mass(r);
        let p = ContactParams {
            kn: 1e5,
            eta: 0.0,
            mu: 0.5,
            ..ContactParams::default()
        };
        let mut c = hooke_with_history(&p, KT_OVER_KN_LAMMPS, GAMMAT_OVER_GAMMAN_LAMMPS);
        c.gamma_t = (c.kt * 2.0 * m / 7.0).sqrt(); // half critical for the rolling mode
        let a = 5.0 / 7.0 * mu_r * g;
        let t_stop = v0 / a;
        let run = roll_with_cdt(m, r, &c, m * g, mu_r, v0, 1.5 * t_stop);
        let at = |t: f64| run[run.iter().position(|row| row[0] >= t).unwrap()];
        let (early, late) = (at(0.2 * t_stop), at(0.7 * t_stop));
        let slope = (late[2] - early[2]) / (late[0] - early[0]);
        eprintln!("cdt deceleration {:.6} / {a:.6}", -slope);
        assert!((-slope / a - 1.0).abs() < 1e-2);
        let rest = run.iter().filter(|row| row[0] > 1.2 * t_stop);
        let residual = rest.map(|row| row[2].abs()).fold(0.0, f64::max);
        eprintln!(
            "cdt residual speed at rest {residual:.3e}, a dt {:.3e}",
            a * (run[1][0] - run[0][0])
        );
        assert!(residual < 1e-3 * v0);
        let stop = run[run.len() - 1][1];
        assert!((stop / (v0 * v0 / (2.0 * a)) - 1.0).abs() < 1e-2);
    }

    #[test]
    fn cdt_torque_opposes_rolling_and_ignores_twist() {
        let n = DVec3::Z;
        let t = rolling_cdt::<f64>(DVec3::new(3.0, 0.0, 0.0), n, 2.0, 0.1, 1e-3);
        assert!((t - DVec3::new(-2e-4, 0.0, 0.0)).length() < 1e-15);
        assert_eq!(rolling_cdt(DVec3::ZERO, n, 2.0, 0.1, 1e-3), DVec3::ZERO);
        assert!(rolling_cdt::<f64>(DVec3::new(0.0, 0.0, 5.0), n, 2.0, 0.1, 1e-3).length() < 1e-18);
    }

    #[test]
    fn epsd2_torque_is_elastic_below_its_cap_and_capped_above() {
        let n = DVec3::Z;
        let (kt, mu_r, r, fn_mag, dt) = (1e5, 0.2, 2e-3, 4.0, 1e-5);
        let s = epsd2_spring(kt, mu_r, r, fn_mag);
        let cap = mu_r * r * fn_mag;
        let w = DVec3::new(0.0, 2.0, 0.7); // rolling about y, twist about z
        let mut spring = DVec3::ZERO;
        let mut elastic_steps = 0;
        loop {
            let roll = rolling_spring_torque::<f64>(spring, w, n, dt, &s);
            if roll.spring.length() >= cap * (1.0 - 1e-12) {
                assert!((roll.torque.length() / cap - 1.0).abs() < 1e-12);
                assert!((unit(roll.torque) + DVec3::Y).length() < 1e-12);
                break;
            }
            elastic_steps += 1;
            let expect = -DVec3::Y * (kt * r * r * 2.0 * dt * elastic_steps as f64);
            assert!((roll.torque - expect).length() < 1e-12 * expect.length());
            spring = roll.spring;
        }
        assert_eq!(elastic_steps, (cap / (kt * r * r * 2.0 * dt)) as usize);
    }

    #[test]
    fn epsd_dashpot_acts_only_below_the_cap() {
        let n = DVec3::Z;
        let inertia = epsd_rolling_inertia(1e-3, 2e-3, f64::INFINITY, f64::INFINITY);
        assert!((inertia / (1.4 * 1e-3 * 4e-6) - 1.0).abs() < 1e-12);
        let s = epsd_spring(1e5, 0.2, 2e-3, 4.0, 0.3, inertia);
        let w = DVec3::X * 0.5;
        let below = rolling_spring_torque(DVec3::ZERO, w, n, 1e-5, &s);
        assert!((below.torque + below.spring + w * s.damping).length() < 1e-15);
        let full = DVec3::X * s.torque_max;
        let above = rolling_spring_torque(full, w, n, 1e-5, &s);
        assert!((above.torque + full).length() < 1e-12 * s.torque_max);
    }

    /// `int_0^a f(r) 2 pi r dr` by the midpoint rule.
    fn over_disc(a: f64, f: impl Fn(f64) -> f64) -> f64 {
        let n = 100_000;
        let h = a / n as f64;
        (0..n)
            .map(|i| (i as f64 + 0.5) * h)
            .map(|r| f(r) * 2.0 * PI * r * h)
            .sum()
    }

    #[test]
    fn marshall_twist_is_a_uniform_disc() {
        let (kt, gamma_t, mu, a, fn_mag) = (3e4, 5.0, 0.4, 1e-4, 2.0);
        let s = marshall_twist(kt, gamma_t, mu, a, fn_mag);
        let area = PI * a * a;
        // Twisting by phi shears the ring at r by r phi against kt per area.
        let k = over_disc(a, |r| kt / area * r * r);
        let damping = over_disc(a, |r| gamma_t / area * r * r);
        let full_slip = over_disc(a, |r| mu * fn_mag / area * r);
        assert!((s.k / k - 1.0).abs() < 1e-6);
        assert!((s.damping / damping - 1.0).abs() < 1e-6);
        assert!((s.torque_max / full_slip - 1.0).abs() < 1e-6);
    }

    /// A patch's twist is its points' own tangential law about the
    /// resultant: the spring and dashpot their shares' second moment, and
    /// the slider their Coulomb bound, exactly where they lie at one
    /// radius (a hexagon pressed evenly) and above it otherwise (the same
    /// corners tilted).
    #[test]
    fn patch_twist_is_its_points_own_law() {
        let n = DVec3::Z;
        let (kt, gamma, mu, fn_mag) = (3e4, 5.0, 0.4, 2.0);
        let hexagon = |tilt: f64| -> std::vec::Vec<DVec3> {
            (0..6)
                .map(|i| {
                    let a = PI / 3.0 * i as f64;
                    let (x, y) = (2e-3 * a.cos(), 2e-3 * a.sin());
                    DVec3::new(x, y, -1e-5 + tilt * x)
                })
                .collect()
        };
        for (tilt, even) in [(0.0, true), (4e-3, false)] {
            let pts = hexagon(tilt);
            let patch = crate::query::pressure_centre::<f64>(&pts, n, 0.0).expect("a patch");
            let c = patch.point;
            // Each point's share of the load, as the patch law gives it.
            let depth2: std::vec::Vec<f64> = pts.iter().map(|p| p.z * p.z).collect();
            let s2: f64 = depth2.iter().sum();
            let lever = |p: &DVec3| DVec3::new(p.x - c.x, p.y - c.y, 0.0).length();
            let moment = |f: &dyn Fn(f64) -> f64| -> f64 {
                pts.iter()
                    .zip(&depth2)
                    .map(|(p, w)| w / s2 * f(lever(p)))
                    .sum()
            };
            let s = patch_twist(kt, gamma, mu, patch.spread2, fn_mag);
            let polar = moment(&|r| r * r);
            assert!((s.k / (kt * polar) - 1.0).abs() < 1e-9, "tilt {tilt}");
            assert!((s.damping / (gamma * polar) - 1.0).abs() < 1e-9);
            let slide = mu * fn_mag * moment(&|r| r);
            if even {
                assert!((s.torque_max / slide - 1.0).abs() < 1e-9);
            } else {
                assert!(s.torque_max > slide * (1.0 + 1e-6));
            }
        }
    }

    #[test]
    fn twisting_spring_sticks_then_slides_at_its_cap() {
        let n = unit(DVec3::new(0.0, 0.6, 0.8));
        let s = TwistSpring {
            k: 2e-3,
            damping: 1e-6,
            torque_max: 5e-6,
        };
        let (w, dt) = (n * 4.0 + DVec3::X * 9.0, 1e-4);
        let mut twist = 0.0;
        for _ in 0..100 {
            let t = twisting_torque::<f64>(twist, w, n, dt, &s);
            let trial = -s.k * (twist + 4.0 * dt) - s.damping * 4.0;
            assert!(t.torque.dot(n).abs() <= s.torque_max * (1.0 + 1e-12));
            assert!((t.torque - n * trial.max(-s.torque_max)).length() < 1e-15);
            assert!((t.torque.dot(n) + s.k * t.twist + s.damping * 4.0).abs() < 1e-15);
            twist = t.twist;
        }
    }
}
