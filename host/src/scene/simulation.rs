//! The `[simulation]` section: gravity, drag, the narrow phase, the sort
//! interval, and time: the step (given, or `"auto"` at a safety fraction
//! of the critical step of the stiffest contact on the lightest pair) and
//! the step count (from the duration or given).

use blaze_kernels::closed_form;
use blaze_kernels::contact_model::time_scales::{hertz_critical_time_step, hertz_max_overlap};
use blaze_kernels::contact_model::{hertz_mindlin, HertzPair};
use blaze_kernels::params::ContactParams;
use serde::Deserialize;

use super::{LoadOptions, Resolver};
use crate::engine::model::{NarrowPhase, TypeDef};
use crate::error::Result;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SimulationSpec {
    #[serde(default)]
    pub(super) name: Option<String>,
    dt: DtSpec,
    #[serde(default)]
    duration: Option<f64>,
    #[serde(default)]
    steps: Option<u64>,
    #[serde(default = "default_gravity")]
    gravity: [f64; 3],
    #[serde(default)]
    drag: f64,
    #[serde(default = "default_sort_interval")]
    pub(super) sort_interval: u32,
    #[serde(default = "default_dt_safety")]
    dt_safety: f64,
    #[serde(default)]
    narrow_phase: Option<String>,
    /// Contact-store slots per particle (scenes with tangential history).
    #[serde(default = "default_contact_slots")]
    contact_slots: u32,
    /// The largest impact speed expected (m/s): bounds Hertz stiffness.
    impact_velocity: Option<f64>,
    /// The overlap guard's limit, a fraction of the radius.
    #[serde(default = "default_overlap_limit")]
    overlap_limit: f64,
    /// `"in_step"` (the default) or `"at_step"`.
    #[serde(default)]
    contact_onset: Option<String>,
}

fn default_overlap_limit() -> f64 {
    crate::engine::guard::OVERLAP_LIMIT
}

/// Contact-store slots per particle: a sphere in a dense bed touches about
/// 6 to 12 others, a resting polyhedron a wall at up to 4 vertices per
/// face, and a small grain among large ones more; 16 fits these.
pub const DEFAULT_CONTACT_SLOTS: u32 = 16;
fn default_contact_slots() -> u32 {
    DEFAULT_CONTACT_SLOTS
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum DtSpec {
    Seconds(f64),
    Word(String),
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
fn default_sort_interval() -> u32 {
    1
}
/// Fraction of the critical step used by `dt = "auto"`: about 16 steps per
/// undamped binary contact (`pi / (0.1 * 2)`), the usual accuracy floor.
pub const DEFAULT_DT_SAFETY: f64 = 0.1;
fn default_dt_safety() -> f64 {
    DEFAULT_DT_SAFETY
}

/// The section resolved.
pub(super) struct Time {
    pub(super) gravity: [f64; 3],
    pub(super) drag: f64,
    pub(super) narrow_phase: NarrowPhase,
    pub(super) dt: f64,
    pub(super) dt_critical: f64,
    pub(super) steps: u64,
    /// 0 when no law has history.
    pub(super) contact_slots: u32,
    pub(super) overlap_limit: f64,
    /// Contacts begin and end at steps: no near contacts.
    pub(super) at_step: bool,
}

/// The contact tables the critical step is taken over.
pub(super) struct Contacts<'a> {
    pub(super) types: &'a [TypeDef],
    pub(super) pair_params: &'a [ContactParams<f64>],
    pub(super) wall_names: Vec<String>,
    pub(super) wall_params: &'a [ContactParams<f64>],
    /// The smallest Rayleigh time of a sphere with Hertz contacts, if any.
    pub(super) rayleigh: Option<f64>,
}

impl Resolver<'_> {
    pub(super) fn time(
        &self,
        sim: &SimulationSpec,
        contacts: &Contacts,
        opts: &LoadOptions,
    ) -> Result<Time> {
        let gravity = self.finite3("simulation.gravity", sim.gravity)?;
        let drag = self.non_negative("simulation.drag", sim.drag)?;
        let history = super::contacts::has_history(contacts.pair_params, contacts.wall_params);
        let narrow_phase = self.narrow_phase(sim, history)?;
        if !(1..=256).contains(&sim.contact_slots) {
            return Err(self.bad(
                "simulation.contact_slots",
                sim.contact_slots,
                "must lie in 1..=256",
            ));
        }
        if sim.sort_interval == 0 {
            return Err(self.bad("simulation.sort_interval", 0, "must be at least 1"));
        }
        let dt_safety = sim.dt_safety;
        if !(dt_safety > 0.0 && dt_safety <= 1.0) {
            return Err(self.bad("simulation.dt_safety", dt_safety, "must lie in (0, 1]"));
        }
        let hertz = match (sim.impact_velocity, contacts.rayleigh) {
            (Some(v), _) => {
                HertzBound::ImpactVelocity(self.positive("simulation.impact_velocity", v)?)
            }
            (None, Some(t)) => HertzBound::Rayleigh(t),
            (None, None) => HertzBound::Rayleigh(f64::INFINITY),
        };
        let (dt_critical, crit_pair) = critical_step(
            contacts.types,
            contacts.pair_params,
            &contacts.wall_names,
            contacts.wall_params,
            hertz,
        );
        let dt = self.time_step(&sim.dt, dt_safety, dt_critical, &crit_pair, opts)?;
        let steps = self.step_count(sim, dt)?;
        Ok(Time {
            gravity,
            drag,
            narrow_phase,
            dt,
            dt_critical,
            steps,
            contact_slots: if history { sim.contact_slots } else { 0 },
            overlap_limit: self.positive("simulation.overlap_limit", sim.overlap_limit)?,
            at_step: self.contact_onset(sim)?,
        })
    }

    /// Whether contacts begin and end at steps (`"at_step"`, the paper's
    /// law) or inside them (`"in_step"`, the window of docs/physics.md).
    fn contact_onset(&self, sim: &SimulationSpec) -> Result<bool> {
        match sim.contact_onset.as_deref() {
            None | Some("in_step") => Ok(false),
            Some("at_step") => Ok(true),
            Some(v) => Err(self.bad(
                "simulation.contact_onset",
                format!("{v:?}"),
                "must be \"in_step\" or \"at_step\"",
            )),
        }
    }

    /// The narrow phase; with tangential history only the flat one, which
    /// evaluates each contact from both sides, each keeping its record.
    fn narrow_phase(&self, sim: &SimulationSpec, history: bool) -> Result<NarrowPhase> {
        let np = match &sim.narrow_phase {
            None => NarrowPhase::Auto,
            Some(v) => NarrowPhase::parse(v).ok_or_else(|| {
                self.bad(
                    "simulation.narrow_phase",
                    format!("{v:?}"),
                    "must be \"flat\", \"dynamic\", \"split\" or \"auto\"",
                )
            })?,
        };
        match (history, np) {
            (false, np) => Ok(np),
            (true, NarrowPhase::Auto | NarrowPhase::Flat) => Ok(NarrowPhase::Flat),
            (true, np) => Err(self.bad(
                "simulation.narrow_phase",
                format!("{:?}", np.name()),
                "a scene with tangential history runs the flat narrow phase only (the split \
                 evaluates each pair once and has no contact store yet)",
            )),
        }
    }

    /// The step: one given in seconds must not exceed the critical step
    /// unless forced; `"auto"` is the safety fraction of it.
    fn time_step(
        &self,
        spec: &DtSpec,
        dt_safety: f64,
        dt_crit: f64,
        crit_pair: &str,
        opts: &LoadOptions,
    ) -> Result<f64> {
        match spec {
            DtSpec::Seconds(dt) => {
                let dt = self.positive("simulation.dt", *dt)?;
                if dt > dt_crit && !opts.force_dt {
                    return Err(self.bad(
                        "simulation.dt",
                        dt,
                        format!(
                            "exceeds the critical time step {dt_crit:.4e} s of {crit_pair}; the explicit scheme would \
                             blow up. Use dt = \"auto\" ({:.4e} s at dt_safety = {dt_safety}) or pass --force-dt",
                            dt_safety * dt_crit
                        ),
                    ));
                }
                Ok(dt)
            }
            DtSpec::Word(w) if w == "auto" => Ok(dt_safety * dt_crit),
            DtSpec::Word(w) => Err(self.bad(
                "simulation.dt",
                format!("\"{w}\""),
                "must be a number of seconds or \"auto\"",
            )),
        }
    }

    /// Steps from the duration (rounded, at least one) or as given.
    fn step_count(&self, sim: &SimulationSpec, dt: f64) -> Result<u64> {
        match (sim.duration, sim.steps) {
            (Some(d), None) => {
                let d = self.positive("simulation.duration", d)?;
                self.steps_from("simulation.duration", d, (d / dt).round(), dt)
            }
            (None, Some(n)) if n > 0 => Ok(n),
            (None, Some(n)) => Err(self.bad("simulation.steps", n, "must be at least 1")),
            _ => Err(self.bad(
                "simulation",
                "duration/steps",
                "give exactly one of duration or steps",
            )),
        }
    }
}

/// What bounds a Hertz contact's stiffness: the largest impact speed the
/// scene states (`simulation.impact_velocity`), or, without one, the
/// Rayleigh time of its spheres.
#[derive(Clone, Copy, Debug)]
pub enum HertzBound {
    ImpactVelocity(f64),
    /// The smallest Rayleigh time of a sphere with Hertz contacts (s).
    Rayleigh(f64),
}

/// Critical step of a Hertz contact at its stiffest: at the largest
/// overlap of an impact at `v`, the normal mode (tangent stiffness) and the
/// tangential one (Mindlin's k_t on the sliding mass `m_t`).
fn hertz_step(p: &ContactParams<f64>, v: f64, m_t: f64) -> f64 {
    let pair = HertzPair {
        y_eff: p.y_eff,
        g_eff: p.g_eff,
        r_eff: p.r_roll,
        m_eff: p.m_eff,
        zeta: p.zeta,
    };
    let k = hertz_mindlin(&pair, hertz_max_overlap(v, &pair));
    let z_t = closed_form::damping_ratio(k.gamma_t, k.kt, m_t);
    hertz_critical_time_step(v, &pair).min(closed_form::critical_time_step(k.kt, m_t, z_t))
}

/// Smallest critical step over every type-type and wall-type contact, and a
/// description of the pair that sets it.
pub fn critical_step(
    types: &[TypeDef],
    pairs: &[ContactParams<f64>],
    wall_names: &[String],
    wall_params: &[ContactParams<f64>],
    hertz: HertzBound,
) -> (f64, String) {
    let n = types.len();
    let mut best = (f64::INFINITY, String::from("no contact"));
    // A polyhedron's contacts lie off its centre, up to its bounding radius:
    // a normal spring k there turns it with stiffness up to k R^2 about its
    // weakest axis, a mode of mass I_min / R^2 that can be lighter than m.
    let modal = |t: &TypeDef| {
        if t.shape == 0 {
            t.mass
        } else {
            let i_min = t.inertia.iter().cloned().fold(f64::INFINITY, f64::min);
            t.mass.min(i_min / (t.radius * t.radius))
        }
    };
    // A tangential spring k_t at the surface moves the contact point with
    // mass 1 / (1/m + R^2/I): 2/7 m for a solid sphere.
    let sliding = |t: &TypeDef| {
        let i_min = t.inertia.iter().cloned().fold(f64::INFINITY, f64::min);
        1.0 / (1.0 / t.mass + t.radius * t.radius / i_min)
    };
    let step = |p: &ContactParams<f64>, m: f64, m_t: f64| {
        if p.y_eff > 0.0 {
            return match hertz {
                HertzBound::ImpactVelocity(v) => hertz_step(p, v, m_t),
                HertzBound::Rayleigh(t) => t,
            };
        }
        let normal =
            closed_form::critical_time_step(p.kn, m, closed_form::damping_ratio(p.eta, p.kn, m));
        if p.kt > 0.0 {
            let z = closed_form::damping_ratio(p.gamma, p.kt, m_t);
            normal.min(closed_form::critical_time_step(p.kt, m_t, z))
        } else {
            normal
        }
    };
    for a in 0..n {
        for b in a..n {
            let p = &pairs[a * n + b];
            let m = closed_form::effective_mass(modal(&types[a]), modal(&types[b]));
            let m_t = closed_form::effective_mass(sliding(&types[a]), sliding(&types[b]));
            let dt = step(p, m, m_t);
            if dt < best.0 {
                best = (dt, format!("contact {} x {}", types[a].name, types[b].name));
            }
        }
    }
    for (w, wall) in wall_names.iter().enumerate() {
        for (t, ty) in types.iter().enumerate() {
            let Some(p) = wall_params.get(w * n + t) else {
                continue;
            };
            let dt = step(p, modal(ty), sliding(ty));
            if dt < best.0 {
                best = (dt, format!("contact {} x wall {}", ty.name, wall));
            }
        }
    }
    best
}
