//! `blaze validate`: verification cases against closed forms and an
//! independent oracle. Each case is a scene, written as TOML so that it goes
//! through the same parser as a user's, run on a chosen backend; the
//! oracles here are independent of the kernels' code.
//!
//! `docs/verification.md` derives every bound.

use std::collections::BTreeSet;
use std::f64::consts::PI;

use blaze_kernels::closed_form;
use blaze_kernels::grid::for_each_neighbour;
use blaze_kernels::query::contact_sphere_sphere;

use crate::backend::cpu::CpuBackend;
use crate::engine::model::Model;
use crate::engine::sim::{build_backend, Device, Precision};
use crate::error::{Error, Result};
use crate::scene::builder::{
    Contact, Discharge, Particle, ParticleType, Particles, SceneBuilder, Shape, Wall,
};
use crate::scene::{parse_scene, LoadOptions, SplitMix64};

/// How a measured value is judged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Criterion {
    /// `|measured - expected| / |expected| <= bound`.
    RelErr(f64),
    /// `|measured - expected| <= bound`.
    AbsErr(f64),
    /// `measured >= bound`.
    AtLeast(f64),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    pub case: String,
    pub quantity: String,
    pub measured: f64,
    pub expected: f64,
    pub criterion: Criterion,
}

impl Check {
    pub fn rel_err(&self) -> f64 {
        if self.expected == 0.0 {
            (self.measured - self.expected).abs()
        } else {
            ((self.measured - self.expected) / self.expected).abs()
        }
    }

    pub fn pass(&self) -> bool {
        match self.criterion {
            Criterion::RelErr(b) => self.rel_err() <= b,
            Criterion::AbsErr(b) => (self.measured - self.expected).abs() <= b,
            Criterion::AtLeast(b) => self.measured >= b,
        }
    }

    pub fn bound_text(&self) -> String {
        match self.criterion {
            Criterion::RelErr(b) => format!("rel <= {b:.1e}"),
            Criterion::AbsErr(b) => format!("abs <= {b:.1e}"),
            Criterion::AtLeast(b) => format!(">= {b}"),
        }
    }
}

/// The cases `blaze validate` knows, in the order it runs them.
pub const CASES: [&str; 10] = [
    "free-fall-drag",
    "impact-sphere-sphere",
    "impact-sphere-wall",
    "hertz-impact",
    "restitution-auto-dt",
    "grid-brute-force",
    "cube-at-rest",
    "cube-on-incline",
    "static-incline",
    "hopper-beverloo",
];

/// Runs one case on `device`.
pub fn run_case(name: &str, device: Device) -> Result<Vec<Check>> {
    match name {
        "free-fall-drag" => free_fall_drag(device),
        "impact-sphere-sphere" => impacts(device, false),
        "impact-sphere-wall" => impacts(device, true),
        "hertz-impact" => hertz_impacts(device),
        "restitution-auto-dt" => restitution_at_auto_dt(device),
        "grid-brute-force" => grid_brute_force(device),
        "cube-at-rest" => cube_at_rest(device),
        "cube-on-incline" => cube_on_incline(device),
        "static-incline" => static_incline(device),
        "hopper-beverloo" => beverloo(device),
        _ => Err(Error::BadOption {
            option: "--case".into(),
            value: name.into(),
            reason: format!("unknown case (known: {})", CASES.join(", ")),
        }),
    }
}

fn scene(text: &str, name: &str) -> Result<Model> {
    parse_scene(text, &format!("<validate:{name}>"), &LoadOptions::default())
}

/// Free fall with quadratic drag, `m dv/dt = m g - alpha v^2`, against
/// `v = sqrt(mg/alpha) tanh(t/tau)`, `x = (m/alpha) ln cosh(t/tau)`,
/// `tau = sqrt(m/(g alpha))` (the paper's Fig. 13, alpha = 0.5).
pub fn free_fall_drag(device: Device) -> Result<Vec<Check>> {
    const CASE: &str = "free-fall-drag";
    let (m, g, alpha, t_end, r) = (1.0_f64, 9.81_f64, 0.5_f64, 2.0_f64, 0.1_f64);
    let density = m / (4.0 / 3.0 * PI * r * r * r);
    let (x_exact, v_exact) = closed_form::free_fall_drag(m, g, alpha, t_end);
    let dts: [f64; 7] = [1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4];
    let mut checks = Vec::new();
    for precision in precisions(device) {
        let mut log_dt = Vec::new();
        let mut log_ex = Vec::new();
        let mut log_ev = Vec::new();
        for &dt in &dts {
            let text = SceneBuilder::new()
                .dt(dt)
                .duration(t_end)
                .gravity([0.0, 0.0, -g])
                .drag(alpha)
                .stats_interval(1000000)
                .material("m")
                .contact("m", "m", Contact::linear(1.0e3).restitution(0.5))
                .sphere_type("ball", r, density, "m")
                .particles(Particles::list("ball").at([0.0; 3]))
                .to_toml();
            let model = scene(&text, CASE)?;
            let mut b = build_backend(&model, device, precision)?;
            for _ in 0..model.steps {
                b.step()?;
            }
            let row = b.snapshot()?[0];
            let ex = ((-row.pos[2]) - x_exact).abs() / x_exact;
            let ev = ((-row.vel[2]) - v_exact).abs() / v_exact;
            log_dt.push(dt.ln());
            log_ex.push(ex.max(1e-300).ln());
            log_ev.push(ev.max(1e-300).ln());
            if dt == 1e-3 || dt == 1e-4 {
                let prec = precision_name(precision);
                // Paper: 0.10 % at 1e-3, 0.010 % at 1e-4. The f64 bound is the
                // second-order truncation error measured at 1e-2 scaled by
                // (dt/1e-2)^2 with a factor 2 margin; the f32 bound adds the
                // rounding of N = t/dt additions, N * 2^-24.
                let n = t_end / dt;
                let bound = match precision {
                    Precision::F64 => 2e-3 * (dt / 1e-2f64).powi(2) * 2.0,
                    Precision::F32 => 2e-3 * (dt / 1e-2f64).powi(2) * 2.0 + n * 2f64.powi(-24),
                };
                checks.push(Check {
                    case: CASE.into(),
                    quantity: format!("x(2 s), dt={dt:.0e}, {prec}"),
                    measured: -row.pos[2],
                    expected: x_exact,
                    criterion: Criterion::RelErr(bound),
                });
                checks.push(Check {
                    case: CASE.into(),
                    quantity: format!("v(2 s), dt={dt:.0e}, {prec}"),
                    measured: -row.vel[2],
                    expected: v_exact,
                    criterion: Criterion::RelErr(bound),
                });
            }
        }
        if precision == Precision::F64 {
            checks.push(Check {
                case: CASE.into(),
                quantity: "convergence order of x, f64".into(),
                measured: slope(&log_dt, &log_ex),
                expected: 2.0,
                criterion: Criterion::AtLeast(1.9),
            });
            checks.push(Check {
                case: CASE.into(),
                quantity: "convergence order of v, f64".into(),
                measured: slope(&log_dt, &log_ev),
                expected: 2.0,
                criterion: Criterion::AtLeast(1.9),
            });
        }
    }
    Ok(checks)
}

/// The precisions a device runs: the GPU runs f32 only, so its cases check
/// f32 against the same bounds and leave the f64 order to the CPU.
fn precisions(device: Device) -> Vec<Precision> {
    if device == Device::Gpu {
        vec![Precision::F32]
    } else {
        vec![Precision::F64, Precision::F32]
    }
}

fn precision_name(p: Precision) -> &'static str {
    match p {
        Precision::F32 => "f32",
        Precision::F64 => "f64",
    }
}

/// Least-squares slope of y against x.
pub fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

/// Restitution coefficients the impact cases sweep.
pub const RESTITUTIONS: [f64; 6] = [0.1, 0.3, 0.5, 0.7, 0.9, 1.0];

/// Both precisions of an impact case. f64 at 2000 steps per contact checks
/// the integrator against the closed forms to truncation accuracy; f32 runs
/// at 200 steps per contact, because at smaller steps the rounding of
/// `x + v dt` (positions near 1e-2 m have an ulp of 1e-9 m, against
/// increments of 1e-6 m) biases the velocity by more than the truncation
/// error (docs/verification.md).
pub fn impacts(device: Device, wall: bool) -> Result<Vec<Check>> {
    let mut checks = Vec::new();
    for p in precisions(device) {
        let s = if p == Precision::F64 { 2000.0 } else { 200.0 };
        checks.extend(impact(device, wall, p, s)?);
    }
    Ok(checks)
}

/// Normal impact of two equal spheres, or of a sphere on a plane, against the
/// linear spring-dashpot closed forms: contact duration `pi/wd`, largest
/// overlap, and the restitution coefficient; with e = 1, kinetic energy.
pub fn impact(
    device: Device,
    wall: bool,
    precision: Precision,
    steps_per_contact: f64,
) -> Result<Vec<Check>> {
    let case = if wall {
        "impact-sphere-wall"
    } else {
        "impact-sphere-sphere"
    };
    let (r, density, kn, v0) = (0.01_f64, 2500.0_f64, 1.0e4_f64, 0.5_f64);
    let mass = density * 4.0 / 3.0 * PI * r * r * r;
    let m_eff = if wall { mass } else { mass / 2.0 };
    // Approach speed: each sphere moves at v0, so 2 v0 between two spheres.
    let v_rel = if wall { v0 } else { 2.0 * v0 };
    let mut checks = Vec::new();
    for e in RESTITUTIONS {
        let zeta = closed_form::damping_ratio_from_restitution(e);
        let t_c = closed_form::contact_duration(kn, m_eff, zeta);
        let d_max = closed_form::max_overlap(v_rel, kn, m_eff, zeta);
        let dt = t_c / steps_per_contact;
        let gap = 0.05 * r;
        let t_end = gap / v0 + 1.5 * t_c;
        let bead = |x: f64, z: f64, v: [f64; 3]| Particle::at([x, 0.0, z]).velocity(v);
        let built = SceneBuilder::new()
            .dt(dt)
            .duration(t_end)
            .gravity([0.0; 3])
            .stats_interval(1)
            .material("glass")
            .contact("glass", "glass", Contact::linear(kn).restitution(e))
            .sphere_type("bead", r, density, "glass");
        let built = if wall {
            built
                .wall(Wall::floor("glass"))
                .particles(Particles::list("bead").with(bead(0.0, r + gap, [0.0, 0.0, -v0])))
        } else {
            built.particles(
                Particles::list("bead")
                    .with(bead(-(r + gap), 0.0, [v0, 0.0, 0.0]))
                    .with(bead(r + gap, 0.0, [-v0, 0.0, 0.0])),
            )
        };
        let text = built.to_toml();
        let model = scene(&text, case)?;
        let mut b = build_backend(&model, device, precision)?;
        let ke0 = b.stats()?.ke_trans;
        let mut in_contact = 0u64;
        let mut deepest = 0.0_f64;
        for _ in 0..model.steps {
            b.step()?;
            let s = b.stats()?;
            if s.contacts + s.wall_contacts > 0 {
                in_contact += 1;
                deepest = deepest.max(s.max_overlap);
            }
        }
        let rows = b.snapshot()?;
        let v_after = if wall {
            rows[0].vel[2]
        } else {
            rows[1].vel[0] - rows[0].vel[0]
        };
        let e_meas = v_after / v_rel;
        let ke1 = b.stats()?.ke_trans;
        let tag = format!("e={e}, {}", precision_name(precision));
        // Contact starts and ends within one step of the sampled ones: 1 step
        // each side, relative 2/steps_per_contact.
        checks.push(Check {
            case: case.into(),
            quantity: format!("contact duration (s), {tag}"),
            measured: in_contact as f64 * dt,
            expected: t_c,
            criterion: Criterion::RelErr(2.0 / steps_per_contact),
        });
        checks.push(Check {
            case: case.into(),
            quantity: format!("max overlap (m), {tag}"),
            measured: deepest,
            expected: d_max,
            // The dashpot force jumps at the onset, which falls anywhere in a
            // step: a phase error up to one step, 2 wd dt = 2 pi / steps.
            criterion: Criterion::RelErr(2.0 * PI / steps_per_contact),
        });
        checks.push(Check {
            case: case.into(),
            quantity: format!("restitution, {tag}"),
            measured: e_meas,
            expected: e,
            criterion: Criterion::RelErr(5e-3),
        });
        if e == 1.0 {
            checks.push(Check {
                case: case.into(),
                quantity: format!("kinetic energy after/before, {tag}"),
                measured: ke1 / ke0,
                expected: 1.0,
                criterion: Criterion::RelErr(1e-4),
            });
        }
    }
    Ok(checks)
}

const AUTO_DT_CASE: &str = "restitution-auto-dt";

/// Onset phases the automatic-step sweep tries: where in a step the
/// contact begins, as a fraction of the step.
const ONSET_PHASES: [f64; 8] = [0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875];

/// The restitution coefficient at the default `dt = "auto"`, for a sphere
/// on a plane under the linear law and two spheres under Hertz's, for each
/// e of [`RESTITUTIONS`]: the worst of [`ONSET_PHASES`] against e within
/// 0.5 %. At the automatic step a strongly damped contact lasts some 30
/// steps, and where the contact begins inside a step is then what decides
/// the rebound (docs/physics.md, "Contacts that begin and end inside a
/// step").
pub fn restitution_at_auto_dt(device: Device) -> Result<Vec<Check>> {
    let mut checks = Vec::new();
    for p in precisions(device) {
        for hertz in [false, true] {
            for e in RESTITUTIONS {
                let mut worst = e;
                for phase in ONSET_PHASES {
                    let e_meas = auto_dt_rebound(device, p, hertz, e, phase)?;
                    if (e_meas / e - 1.0).abs() > (worst / e - 1.0).abs() {
                        worst = e_meas;
                    }
                }
                let law = if hertz {
                    "Hertz, sphere-sphere"
                } else {
                    "linear, sphere-wall"
                };
                checks.push(Check {
                    case: AUTO_DT_CASE.into(),
                    quantity: format!(
                        "restitution, worst of {} onsets, {law}, e={e}, {}",
                        ONSET_PHASES.len(),
                        precision_name(p)
                    ),
                    measured: worst,
                    expected: e,
                    criterion: Criterion::RelErr(5e-3),
                });
            }
        }
    }
    Ok(checks)
}

/// One rebound of [`restitution_at_auto_dt`]: the beads start a whole
/// number of steps plus `phase` of one from touching, at the automatic
/// step of the scene.
fn auto_dt_rebound(device: Device, p: Precision, hertz: bool, e: f64, phase: f64) -> Result<f64> {
    let (r, density, v) = (0.005_f64, 2500.0_f64, 0.5_f64);
    let scene_with = |gap: f64, duration: f64| {
        let contact = if hertz {
            Contact::hertz().restitution(e)
        } else {
            Contact::linear(1.0e4).restitution(e)
        };
        let b = SceneBuilder::new()
            .dt_auto()
            .duration(duration)
            .gravity([0.0; 3])
            .stats_interval(1)
            .impact_velocity(v)
            .elastic_material("glass", 5.0e8, 0.3)
            .contact("glass", "glass", contact)
            .sphere_type("bead", r, density, "glass");
        let at = |x: f64, z: f64, u: [f64; 3]| Particle::at([x, 0.0, z]).velocity(u);
        if hertz {
            b.particles(
                Particles::list("bead")
                    .with(at(-(r + gap / 2.0), 0.0, [v / 2.0, 0.0, 0.0]))
                    .with(at(r + gap / 2.0, 0.0, [-v / 2.0, 0.0, 0.0])),
            )
        } else {
            b.wall(Wall::floor("glass"))
                .particles(Particles::list("bead").with(at(0.0, r + gap, [0.0, 0.0, -v])))
        }
        .to_toml()
    };
    let dt = scene(&scene_with(r, 1.0), AUTO_DT_CASE)?.dt;
    let gap = v * dt * (10.0 + phase);
    // Long enough for the slowest (Hertz at e = 1, some 200 steps) to part.
    let model = scene(
        &scene_with(gap, (10.0 + phase) * dt + 400.0 * dt),
        AUTO_DT_CASE,
    )?;
    let mut b = build_backend(&model, device, p)?;
    for _ in 0..model.steps {
        b.step()?;
    }
    let rows = b.snapshot()?;
    Ok(if hertz {
        (rows[1].vel[0] - rows[0].vel[0]) / v
    } else {
        rows[0].vel[2] / v
    })
}

/// Contact pairs found through the sorted grid against the O(N^2) set, for
/// random polydisperse clouds (radius ratio 2), some particles outside the
/// grid's domain. On the GPU, whose pairs stay on the device, the count of
/// contacts its grid finds must equal the brute-force count.
pub fn grid_brute_force(device: Device) -> Result<Vec<Check>> {
    const CASE: &str = "grid-brute-force";
    let mut checks = Vec::new();
    for (seed, n) in [(1u64, 500usize), (2, 2000), (3, 4000)] {
        if device == Device::Gpu {
            let (model, brute_pairs) = random_cloud(seed, n)?;
            let mut b = crate::backend::cuda::CudaBackend::new(
                &model,
                crate::backend::cuda::Layout::Sorted,
            )?;
            let found = crate::backend::Backend::stats(&mut b)?.contacts;
            checks.push(Check {
                case: CASE.into(),
                quantity: format!("pairs found on the GPU, N={n}, seed {seed}"),
                measured: found as f64,
                expected: brute_pairs.len() as f64,
                criterion: Criterion::AbsErr(0.0),
            });
            continue;
        }
        let (grid_pairs, brute_pairs) = contact_pairs_grid_vs_brute(seed, n)?;
        let missing = brute_pairs.difference(&grid_pairs).count();
        let extra = grid_pairs.difference(&brute_pairs).count();
        checks.push(Check {
            case: CASE.into(),
            quantity: format!("pairs found, N={n}, seed {seed}"),
            measured: grid_pairs.len() as f64,
            expected: brute_pairs.len() as f64,
            criterion: Criterion::AbsErr(0.0),
        });
        checks.push(Check {
            case: CASE.into(),
            quantity: format!("pairs missed or extra, N={n}"),
            measured: (missing + extra) as f64,
            expected: 0.0,
            criterion: Criterion::AbsErr(0.0),
        });
    }
    Ok(checks)
}

/// A random cloud as a model, and its contact pairs by brute force.
pub fn random_cloud(seed: u64, n: usize) -> Result<(Model, BTreeSet<(u32, u32)>)> {
    let mut rng = SplitMix64(seed);
    let (r_small, r_big) = (0.005_f64, 0.01_f64);
    // Box side for a volume fraction near 0.3 of mean-size spheres; some of
    // the cloud lies outside the declared domain, to exercise clamping.
    let vol = n as f64 * 4.0 / 3.0 * PI * 0.0075f64.powi(3);
    let side = (vol / 0.3).cbrt();
    let mut cloud = SceneBuilder::new()
        .dt(1e-6)
        .steps(1)
        .gravity([0.0; 3])
        .domain([0.1 * side; 3], [0.9 * side; 3])
        .material("m")
        .contact("m", "m", Contact::linear(1.0e3).restitution(0.5))
        .sphere_type("small", r_small, 1000.0, "m")
        .sphere_type("big", r_big, 1000.0, "m");
    let mut radii = Vec::new();
    for i in 0..n {
        let big = rng.next_f64() < 0.5;
        let p: Vec<f64> = (0..3).map(|_| rng.next_f64() * side).collect();
        radii.push(if big { r_big } else { r_small });
        cloud = cloud
            .particles(Particles::list(if big { "big" } else { "small" }).at([p[0], p[1], p[2]]));
        let _ = i;
    }
    let model = scene(&cloud.to_toml(), "grid-brute-force")?;
    let pos: Vec<[f64; 3]> = model.particles.iter().map(|p| p.pos).collect();
    let mut brute = BTreeSet::new();
    for i in 0..n {
        for j in i + 1..n {
            let d2: f64 = (0..3).map(|k| (pos[i][k] - pos[j][k]).powi(2)).sum();
            if d2 < (radii[i] + radii[j]).powi(2) {
                brute.insert((i as u32, j as u32));
            }
        }
    }
    Ok((model, brute))
}

/// Contact pairs by particle id, lower id first.
pub type PairSet = BTreeSet<(u32, u32)>;

/// Builds a random cloud, runs the CPU backend's grid build, and returns the
/// contact pairs (by particle id) found through the grid and by brute force.
pub fn contact_pairs_grid_vs_brute(seed: u64, n: usize) -> Result<(PairSet, PairSet)> {
    let (model, brute) = random_cloud(seed, n)?;
    let b = CpuBackend::<f64>::new(&model)?;
    let (g, s) = (b.grid(), b.state());
    let mut found = BTreeSet::new();
    for i in 0..s.len() {
        let ri = model.types[s.ptype[i] as usize].radius;
        for_each_neighbour(s.pos[i], &g.params, &g.cell_start, &g.cell_end, |j| {
            if j == i {
                return;
            }
            let rj = model.types[s.ptype[j] as usize].radius;
            if contact_sphere_sphere(s.pos[i], ri, s.pos[j], rj, i < j, 0.0).is_some() {
                let (a, c) = (s.id[i], s.id[j]);
                found.insert((a.min(c), a.max(c)));
            }
        });
    }
    Ok((found, brute))
}

/// Head-on impacts of two equal elastic spheres under Hertz's law
/// (`normal = "hertz"`), against Hertz theory: at approach speeds 0.1, 1
/// and 3 m/s, the largest overlap `(15 m* v^2 / (16 Y* sqrt(R*)))^(2/5)`
/// and the contact duration `2.9432 delta_max / v`; then, at 1 m/s, the
/// restitution coefficient the damping was set for (0.5 and 0.9).
pub fn hertz_impacts(device: Device) -> Result<Vec<Check>> {
    let mut checks = Vec::new();
    for p in precisions(device) {
        for v in [0.1, 1.0, 3.0] {
            checks.extend(hertz_impact(device, p, v, 1.0)?);
        }
        for e in [0.5, 0.9] {
            checks.extend(hertz_impact(device, p, 1.0, e)?);
        }
    }
    Ok(checks)
}

/// One [`hertz_impacts`] impact at approach speed `v` and restitution `e`.
fn hertz_impact(device: Device, precision: Precision, v: f64, e: f64) -> Result<Vec<Check>> {
    use blaze_kernels::contact_model::time_scales::{hertz_contact_duration, hertz_max_overlap};
    use blaze_kernels::contact_model::{ElasticMaterial, HertzPair};
    const CASE: &str = "hertz-impact";
    let (r, density, youngs, poisson) = (0.005_f64, 2500.0_f64, 5.0e8_f64, 0.3_f64);
    let mass = density * 4.0 / 3.0 * PI * r * r * r;
    let m = ElasticMaterial { youngs, poisson };
    let pair = HertzPair::new(m, m, r / 2.0, mass / 2.0, 0.0);
    let (d_max, t_c) = (
        hertz_max_overlap(v, &pair),
        hertz_contact_duration(v, &pair),
    );
    let steps_per_contact = if precision == Precision::F64 {
        4000.0
    } else {
        400.0
    };
    let dt = t_c / steps_per_contact;
    let gap = d_max;
    let text = SceneBuilder::new()
        .dt(dt)
        .duration(gap / v + 1.5 * t_c)
        .gravity([0.0; 3])
        .stats_interval(1)
        .impact_velocity(2.0 * v)
        .elastic_material("glass", youngs, poisson)
        .contact("glass", "glass", Contact::hertz().restitution(e))
        .sphere_type("bead", r, density, "glass")
        .particles(
            Particles::list("bead")
                .with(Particle::at([-(r + gap / 2.0), 0.0, 0.0]).velocity([v / 2.0, 0.0, 0.0]))
                .with(Particle::at([r + gap / 2.0, 0.0, 0.0]).velocity([-v / 2.0, 0.0, 0.0])),
        )
        .to_toml();
    let model = scene(&text, CASE)?;
    let mut b = build_backend(&model, device, precision)?;
    let (mut in_contact, mut deepest) = (0u64, 0.0_f64);
    for _ in 0..model.steps {
        b.step()?;
        let s = b.stats()?;
        if s.contacts > 0 {
            in_contact += 1;
            deepest = deepest.max(s.max_overlap);
        }
    }
    let rows = b.snapshot()?;
    let e_meas = (rows[1].vel[0] - rows[0].vel[0]) / v;
    let tag = format!("v={v} m/s, e={e}, {}", precision_name(precision));
    let mut checks = vec![Check {
        case: CASE.into(),
        quantity: format!("restitution, {tag}"),
        measured: e_meas,
        expected: e,
        criterion: Criterion::RelErr(5e-3),
    }];
    if e == 1.0 {
        checks.push(Check {
            case: CASE.into(),
            quantity: format!("max overlap (m), {tag}"),
            measured: deepest,
            expected: d_max,
            criterion: Criterion::RelErr(2.0 * PI / steps_per_contact),
        });
        checks.push(Check {
            case: CASE.into(),
            quantity: format!("contact duration (s), {tag}"),
            measured: in_contact as f64 * dt,
            expected: t_c,
            criterion: Criterion::RelErr(2.0 / steps_per_contact),
        });
    }
    Ok(checks)
}

/// The cube of the polyhedron cases: half-size 1 cm, 2,500 kg/m^3.
const CUBE_HALF: f64 = 0.01;
const CUBE_K: f64 = 1.0e4;
/// The cube cases' restitution against the plane.
const CUBE_E: f64 = 0.3;

fn cube_scene(
    plane_normal: [f64; 3],
    q: [f64; 4],
    centre: [f64; 3],
    mu: f64,
    steps: u64,
) -> String {
    cube_scene_with(
        plane_normal,
        q,
        centre,
        Contact::linear(CUBE_K).restitution(CUBE_E).friction(mu),
        steps,
    )
}

fn cube_scene_with(
    plane_normal: [f64; 3],
    q: [f64; 4],
    centre: [f64; 3],
    law: Contact,
    steps: u64,
) -> String {
    SceneBuilder::new()
        .dt_auto()
        .steps(steps)
        .stats_interval(1000)
        .material("glass")
        .contact("glass", "glass", law)
        .particle_type(ParticleType::new(
            "cube",
            Shape::Box([CUBE_HALF; 3]),
            2500.0,
            "glass",
        ))
        .wall(Wall::plane([0.0; 3], plane_normal, "glass"))
        .particles(Particles::list("cube").with(Particle::at(centre).orientation(q)))
        .to_toml()
}

/// A cube released flat just above a plane settles on its lower face, one
/// patch contact carrying m g: it rests at penetration `m g / K_N` (as on
/// a particle of the same material), level, and still. Checked after 10^5 steps:
/// depth, tilt, horizontal drift and the largest speed over the last
/// 10^4 steps.
pub fn cube_at_rest(device: Device) -> Result<Vec<Check>> {
    cube_at_rest_with(device, precisions(device)[0])
}

/// [`cube_at_rest`] in a chosen precision.
pub fn cube_at_rest_with(device: Device, precision: Precision) -> Result<Vec<Check>> {
    const CASE: &str = "cube-at-rest";
    let g = 9.81;
    let m = 2500.0 * (2.0 * CUBE_HALF).powi(3);
    let delta = m * g / CUBE_K;
    let text = cube_scene(
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, CUBE_HALF + 1e-4],
        0.5,
        100_000,
    );
    let model = scene(&text, CASE)?;
    // f64: truncation-level bounds. f32: the rest height z (near 1e-2 m)
    // has an ulp u = 9.3e-10 m, and a velocity v with v dt < u / 2 does
    // not move the cube at all: it sits still with such a velocity, held
    // there by the spring's residual at a frozen height, K e = eta v. So the state's speed is resolved only to u / (2 dt) (1e-5 m/s
    // here), and the frozen depth to e = eta u / (2 K dt) plus u (2e-3 of
    // the depth). Tilt and drift are not frozen this way: q's small
    // components and x, y near 0 have fine ulps.
    let (depth_bound, speed_bound, still_bound) = if precision == Precision::F64 {
        (1e-6, 1e-9, 1e-9)
    } else {
        let z = (CUBE_HALF - delta) as f32;
        let u = f64::from(f32::from_bits(z.to_bits() + 1) - z);
        let eta = closed_form::damping_coefficient(
            closed_form::damping_ratio_from_restitution(CUBE_E),
            CUBE_K,
            m,
        );
        let v_floor = u / (2.0 * model.dt);
        ((eta * v_floor / CUBE_K + u) / delta, v_floor, 1e-6)
    };
    let mut b = build_backend(&model, device, precision)?;
    let mut max_speed = 0.0f64;
    for k in 0..model.steps {
        b.step()?;
        if k >= model.steps - 10_000 {
            let r = b.snapshot()?[0];
            let v = (r.vel[0].powi(2) + r.vel[1].powi(2) + r.vel[2].powi(2)).sqrt();
            let w = (r.angvel[0].powi(2) + r.angvel[1].powi(2) + r.angvel[2].powi(2)).sqrt();
            max_speed = max_speed.max(v + w * CUBE_HALF * 3f64.sqrt());
        }
    }
    let r = b.snapshot()?[0];
    let tilt = 2.0 * (r.quat[1].powi(2) + r.quat[2].powi(2)).sqrt().asin();
    let drift = (r.pos[0].powi(2) + r.pos[1].powi(2)).sqrt();
    Ok(vec![
        Check {
            case: CASE.into(),
            quantity: format!("rest penetration (m), {}", precision_name(precision)),
            measured: CUBE_HALF - r.pos[2],
            expected: delta,
            criterion: Criterion::RelErr(depth_bound),
        },
        Check {
            case: CASE.into(),
            quantity: "tilt after 1e5 steps (rad)".into(),
            measured: tilt,
            expected: 0.0,
            criterion: Criterion::AbsErr(still_bound),
        },
        Check {
            case: CASE.into(),
            quantity: "horizontal drift (m)".into(),
            measured: drift,
            expected: 0.0,
            criterion: Criterion::AbsErr(still_bound),
        },
        Check {
            case: CASE.into(),
            quantity: "max point speed, last 1e4 steps (m/s)".into(),
            measured: max_speed,
            expected: 0.0,
            criterion: Criterion::AbsErr(speed_bound),
        },
    ])
}

/// A cube on a plane inclined by theta, with friction mu = 0.5
/// (tan theta* = 0.5 at 26.6 degrees). Above the threshold it slides with
/// acceleration g (sin theta - mu cos theta). Below it, the history-free
/// law of eq. 3 has no true static friction: the cube does not accelerate
/// but creeps at the speed where the viscous branch of its one patch
/// contact balances gravity, `m g sin theta / gamma`.
pub fn cube_on_incline(device: Device) -> Result<Vec<Check>> {
    cube_on_incline_with(device, precisions(device)[0])
}

/// [`cube_on_incline`] in a chosen precision.
pub fn cube_on_incline_with(device: Device, precision: Precision) -> Result<Vec<Check>> {
    const CASE: &str = "cube-on-incline";
    let (g, mu) = (9.81, 0.5);
    let m = 2500.0 * (2.0 * CUBE_HALF).powi(3);
    let gamma = 2.0 * (CUBE_K * m).sqrt();
    let mut checks = Vec::new();
    for theta_deg in [20.0f64, 35.0] {
        let th = theta_deg.to_radians();
        let n = [-th.sin(), 0.0, th.cos()];
        // Rotation about y by -theta turns +z into n.
        let q = [(-th / 2.0).cos(), 0.0, (-th / 2.0).sin(), 0.0];
        let lift = CUBE_HALF + 2e-6;
        let text = cube_scene(n, q, [n[0] * lift, 0.0, n[2] * lift], mu, 1);
        let model = scene(&text, CASE)?;
        let (t1, t2) = (0.2, 0.4);
        let mut b = build_backend(&model, device, precision)?;
        let downhill = [-th.cos(), 0.0, -th.sin()];
        let speed = |b: &mut Box<dyn crate::backend::Backend>| -> Result<f64> {
            let r = b.snapshot()?[0];
            Ok(r.vel[0] * downhill[0] + r.vel[2] * downhill[2])
        };
        let steps = (t1 / model.dt).round() as u64;
        for _ in 0..steps {
            b.step()?;
        }
        let v1 = speed(&mut b)?;
        for _ in 0..steps {
            b.step()?;
        }
        let v2 = speed(&mut b)?;
        let tag = format!("theta={theta_deg} deg, {}", precision_name(precision));
        if th.tan() > mu {
            let a = g * (th.sin() - mu * th.cos());
            // f64: 1e-3. f32 adds the depth's resolution: the depth
            // (about m g cos / K = 2e-5 m) is a difference of positions
            // of size |x|, known to |x| 2^-24 each, and friction is
            // mu K delta, so the sliding resistance mu g cos may be off by
            // that fraction of delta.
            let bound = match precision {
                Precision::F64 => 1e-3,
                Precision::F32 => {
                    let r = b.snapshot()?[0];
                    let x = r.pos.iter().map(|c| c.abs()).fold(0.0, f64::max) + CUBE_HALF;
                    let delta = m * g * th.cos() / CUBE_K;
                    1e-3 + mu * g * th.cos() * (x * 2f64.powi(-24) * 2.0 / delta) / a
                }
            };
            checks.push(Check {
                case: CASE.into(),
                quantity: format!("sliding acceleration (m/s^2), {tag}"),
                measured: (v2 - v1) / (t2 - t1),
                expected: a,
                criterion: Criterion::RelErr(bound),
            });
        } else {
            // No acceleration: it holds (up to creep).
            checks.push(Check {
                case: CASE.into(),
                quantity: format!("acceleration (m/s^2), {tag}"),
                measured: (v2 - v1) / (t2 - t1),
                expected: 0.0,
                criterion: Criterion::AbsErr(1e-3),
            });
            // The one contact in the viscous branch, gamma v = m g sin.
            checks.push(Check {
                case: CASE.into(),
                quantity: format!("creep speed (m/s), {tag}"),
                measured: v2,
                expected: m * g * th.sin() / gamma,
                criterion: Criterion::RelErr(1e-3),
            });
        }
    }
    Ok(checks)
}

/// The cube of the incline cases with a tangential spring in its patch
/// contact (`tangential = "history"`, k_t = 2/7 K_N), settled flat on a
/// level plane, then gravity tilted to theta (the plane inclined) with
/// mu = 0.5, slowly (over 0.1 s, many tangential periods), so that the
/// statics hold at every angle on the way. Below the friction angle (10,
/// 15, 20 degrees) the spring holds it: it comes to rest (speed along the
/// plane below 1e-7 m/s), displaced down the slope by the spring's
/// deflection `m g sin / k_t` plus the rocking of the patch
/// ([`incline_rest_displacement`]). Above the friction angle (35 degrees)
/// it slides at `g (sin - mu cos)`.
pub fn static_incline(device: Device) -> Result<Vec<Check>> {
    static_incline_with(device, precisions(device)[0])
}

/// [`static_incline`] in a chosen precision.
pub fn static_incline_with(device: Device, precision: Precision) -> Result<Vec<Check>> {
    const CASE: &str = "static-incline";
    let (g, mu) = (9.81, 0.5);
    let m = 2500.0 * (2.0 * CUBE_HALF).powi(3);
    let kt = blaze_kernels::contact_model::KT_OVER_KN_LAMMPS * CUBE_K;
    let law = Contact::linear(CUBE_K)
        .restitution(CUBE_E)
        .friction(mu)
        .history();
    let text = cube_scene_with(
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, CUBE_HALF + 2e-6],
        law,
        1,
    );
    let model = scene(&text, CASE)?;
    let steps = |t: f64| (t / model.dt).round() as u64;
    let tag = precision_name(precision);
    let mut checks = Vec::new();
    for theta_deg in [10.0f64, 15.0, 20.0, 35.0] {
        let th = theta_deg.to_radians();
        let mut b = build_backend(&model, device, precision)?;
        for _ in 0..steps(0.1) {
            b.step()?;
        }
        let x0 = b.snapshot()?[0].pos[0];
        // Downhill is +x.
        const RAMP: u32 = 200;
        for k in 1..=RAMP {
            let a = th * f64::from(k) / f64::from(RAMP);
            b.set_gravity([g * a.sin(), 0.0, -g * a.cos()])?;
            for _ in 0..steps(0.1 / f64::from(RAMP)) {
                b.step()?;
            }
        }
        if th.tan() > mu {
            let (t1, t2) = (0.05, 0.15);
            for _ in 0..steps(t1) {
                b.step()?;
            }
            let v1 = b.snapshot()?[0].vel[0];
            for _ in 0..steps(t2 - t1) {
                b.step()?;
            }
            let v2 = b.snapshot()?[0].vel[0];
            checks.push(Check {
                case: CASE.into(),
                quantity: format!("sliding acceleration (m/s^2), theta={theta_deg} deg, {tag}"),
                measured: (v2 - v1) / (t2 - t1),
                expected: g * (th.sin() - mu * th.cos()),
                criterion: Criterion::RelErr(2e-3),
            });
            continue;
        }
        for _ in 0..steps(0.2) {
            b.step()?;
        }
        let mut speed = 0.0f64;
        for _ in 0..steps(0.05) {
            b.step()?;
            let r = b.snapshot()?[0];
            speed = speed.max(r.vel[0].hypot(r.vel[1]));
        }
        let r = b.snapshot()?[0];
        checks.push(Check {
            case: CASE.into(),
            quantity: format!(
                "speed along the slope, last 0.05 s (m/s), theta={theta_deg} deg, {tag}"
            ),
            measured: speed,
            expected: 0.0,
            criterion: Criterion::AbsErr(1e-7),
        });
        let expected = incline_rest_displacement(m, th, kt);
        checks.push(Check {
            case: CASE.into(),
            quantity: format!("displacement down the slope (m), theta={theta_deg} deg, {tag}"),
            measured: r.pos[0] - x0,
            expected,
            criterion: Criterion::RelErr(1e-3),
        });
    }
    Ok(checks)
}

/// The static displacement of [`static_incline`]'s cube at `theta`: the
/// tangential spring's deflection, `m g sin / k_t`, plus the rocking of the
/// centre of mass over the contact point, `u h` for a tilt u and the
/// contact point h below the centre. The patch law (docs/physics.md)
/// fixes u: tilted, the face's corners are `c + e` deep downhill and
/// `c - e` uphill (`e = u a / 2`); their resultant `K (c^2 + e^2) / c`
/// carries the normal load `K D` and acts `a c e / (c^2 + e^2) = a e / D`
/// down the slope of the face's centre, which lies `e` up the slope of the
/// centre of mass; balancing the friction couple puts the resultant
/// `h tan` down the slope of the centre of mass: `e (a / D - 1) = h tan`.
fn incline_rest_displacement(m: f64, theta: f64, kt: f64) -> f64 {
    let w = m * 9.81;
    let (sin, cos) = theta.sin_cos();
    let depth = w * cos / CUBE_K;
    // The contact point sits half the depth above the face.
    let h = CUBE_HALF - depth / 2.0;
    let a = 2.0 * CUBE_HALF;
    let e = h * (sin / cos) * depth / (a - depth);
    w * sin / kt + 2.0 * e / a * h
}

/// Beverloo's correlation for the discharge of coarse, cohesionless grains
/// through a circular orifice of diameter `D` (Beverloo, Leniger & van de
/// Velde 1961, Chem. Eng. Sci. 15, 260): `W = C rho_b sqrt(g) (D - k d)^2.5`,
/// with C = 0.58 (their fit over seeds) and k = 1.4 (Nedderman et al. 1982,
/// Chem. Eng. Sci. 37, 1597, the value for spheres; the empty annulus is
/// about k d / 2 wide). Our outlets are square, of side L: D is the circle
/// of equal area, 2 L / sqrt(pi).
pub const BEVERLOO_C: f64 = 0.58;
pub const BEVERLOO_K: f64 = 1.4;

/// Bead diameter and density, and the square outlets (in diameters) of the
/// hopper discharge case.
const BEV_D: f64 = 0.006;
const BEV_RHO: f64 = 2500.0;
const BEV_OUTLETS: [f64; 3] = [5.0, 6.5, 8.0];
const BEV_GATE: f64 = 0.25;

fn beverloo_scene(outlet: f64) -> String {
    let (r, d) = (BEV_D / 2.0, BEV_D);
    let bin = 24.0 * d;
    let s = 1.1 * d;
    let n = 21usize;
    let o = -(n as f64 - 1.0) / 2.0 * s;
    SceneBuilder::new()
        .dt_auto()
        .duration(1.0)
        .discharge(Discharge::below(-0.02).remove(true))
        .material("glass")
        .contact(
            "glass",
            "glass",
            Contact::linear(2.0e3).restitution(0.5).friction(0.5),
        )
        .sphere_type("bead", r, BEV_RHO, "glass")
        .wall(
            Wall::hopper([0.0; 3], [bin, bin], [outlet, outlet], 0.25, "glass").gate_open(BEV_GATE),
        )
        .particles(
            Particles::grid("bead", [o, o, r + 0.001], s, [n as u64, n as u64, 14])
                .jitter(0.5)
                .seed(11),
        )
        .to_toml()
}

/// Hopper discharge of monodisperse beads through three square outlets
/// against Beverloo's correlation: the steady rate (the slope of the
/// discharged mass from 0.1 s after the gate opens to 60 % of the
/// discharge) within 20 % of the correlation at each outlet, and the
/// exponent fitted to log W against log(D - k d) within 0.4 of 2.5. The
/// bulk density is measured: the settled bed's mass over its volume.
pub fn beverloo(device: Device) -> Result<Vec<Check>> {
    const CASE: &str = "hopper-beverloo";
    let g = 9.81_f64;
    let mut checks = Vec::new();
    let mut fit = Vec::new();
    for &k_outlet in &BEV_OUTLETS {
        let outlet = k_outlet * BEV_D;
        let model = scene(&beverloo_scene(outlet), CASE)?;
        let mut b = build_backend(&model, device, Precision::F32)?;
        let every = ((0.005 / model.dt).round() as u64).max(1);
        let mut series = Vec::new();
        let mut bed_top = 0.0;
        for step in 1..=model.steps {
            b.step()?;
            if step % every == 0 {
                let s = b.stats()?;
                series.push((s.time, s.discharged_mass));
                if s.time < BEV_GATE && s.time + model.dt * every as f64 >= BEV_GATE {
                    // The settled bed's height: the highest bead top.
                    bed_top =
                        b.snapshot()?.iter().map(|r| r.pos[2]).fold(0.0, f64::max) + BEV_D / 2.0;
                }
            }
        }
        let total: f64 = model.particles.len() as f64 * model.types[0].mass;
        let bin = 24.0 * BEV_D;
        let rho_b = total / (bin * bin * bed_top.max(1e-9));
        let window: Vec<(f64, f64)> = series
            .iter()
            .copied()
            .filter(|(t, m)| *t >= BEV_GATE + 0.1 && *m <= 0.6 * total)
            .collect();
        let rate = slope_of(&window);
        let d_eq = 2.0 * outlet / PI.sqrt();
        let w_bev = BEVERLOO_C * rho_b * g.sqrt() * (d_eq - BEVERLOO_K * BEV_D).powf(2.5);
        checks.push(Check {
            case: CASE.into(),
            quantity: format!(
                "flow rate (kg/s), outlet {k_outlet} d (bulk density {rho_b:.0} kg/m3, {} samples)",
                window.len()
            ),
            measured: rate,
            expected: w_bev,
            criterion: Criterion::RelErr(0.2),
        });
        fit.push(((d_eq - BEVERLOO_K * BEV_D).ln(), rate.max(1e-300).ln()));
    }
    checks.push(Check {
        case: CASE.into(),
        quantity: format!(
            "Beverloo exponent fitted over outlets {BEV_OUTLETS:?} d (k = {BEVERLOO_K})"
        ),
        measured: slope_of(&fit),
        expected: 2.5,
        criterion: Criterion::AbsErr(0.4),
    });
    Ok(checks)
}

fn slope_of(p: &[(f64, f64)]) -> f64 {
    let (x, y): (Vec<f64>, Vec<f64>) = p.iter().copied().unzip();
    if p.len() < 2 {
        f64::NAN
    } else {
        slope(&x, &y)
    }
}
