//! The `[[material]]` and `[[contact]]` sections: material names, the
//! contact law of each material pair, and the law resolved into the
//! kernels' parameters for every type pair and every wall-type pair (the
//! damping from the restitution or ratio at the pair's effective mass).

use std::collections::HashMap;

use blaze_kernels::closed_form;
use blaze_kernels::contact_model::time_scales::rayleigh_time;
use blaze_kernels::contact_model::{effective_shear, effective_youngs, ElasticMaterial};
use blaze_kernels::params::{ContactParams, ROLL_CDT, ROLL_EPSD2};
use serde::Deserialize;

use super::Resolver;
use crate::engine::model::{TypeDef, WallPlane};
use crate::error::Result;
use crate::scene::mesh::MeshWall;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MaterialSpec {
    name: String,
    /// Young's modulus (Pa) and Poisson's ratio: the Hertz law's.
    youngs_modulus: Option<f64>,
    poisson_ratio: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ContactSpec {
    materials: [String; 2],
    /// "linear" (the default) or "hertz".
    normal: Option<String>,
    stiffness: Option<f64>,
    restitution: Option<f64>,
    damping_ratio: Option<f64>,
    damping: Option<f64>,
    #[serde(default)]
    friction: f64,
    #[serde(default)]
    tangential_damping: Option<f64>,
    /// "viscous" (eq. 3, the default) or "history" (a tangential spring).
    #[serde(default)]
    tangential: Option<String>,
    tangential_stiffness: Option<f64>,
    /// mu_r of the rolling resistance (sphere contacts, with history).
    rolling_friction: Option<f64>,
    /// The rolling model: "cdt" (the default) or "epsd2".
    rolling: Option<String>,
}

/// `kt / K_N` by default (LAMMPS' `gran/hooke/history`): a solid sphere's
/// tangential mode then has the normal mode's period.
const KT_OVER_KN: f64 = blaze_kernels::contact_model::KT_OVER_KN_LAMMPS;
/// `gamma_t / eta` by default (LAMMPS' `gran/hooke/history`).
const GAMMAT_OVER_ETA: f64 = blaze_kernels::contact_model::GAMMAT_OVER_GAMMAN_LAMMPS;

/// Whether some resolved law has a tangential spring that can act (mu > 0)
/// or is Hertz's (which runs in the kernels' variants with the store): the
/// scene then needs the contact store.
pub(super) fn has_history(pairs: &[ContactParams<f64>], walls: &[ContactParams<f64>]) -> bool {
    pairs
        .iter()
        .chain(walls)
        .any(|p| p.mu > 0.0 && p.kt > 0.0 || p.y_eff > 0.0)
}

impl ContactSpec {
    /// Whether the law has a tangential spring (checked by `check_contact`).
    fn history(&self) -> bool {
        self.tangential.as_deref() == Some("history")
    }

    fn hertz(&self) -> bool {
        self.normal.as_deref() == Some("hertz")
    }

    /// The rolling model's code (checked by `check_history`).
    fn rolling_model(&self) -> u32 {
        match self.rolling.as_deref() {
            Some("epsd2") => ROLL_EPSD2,
            _ => ROLL_CDT,
        }
    }

    /// The linear law's stiffness (`check_contact` insists on it).
    fn kn(&self) -> f64 {
        self.stiffness.unwrap_or(0.0)
    }
}

/// The materials and the law of each pair of them; a law keeps the index
/// of the `[[contact]]` entry it came from, for messages.
pub(super) struct Laws<'s> {
    pub(super) materials: Vec<String>,
    /// Each material's elastic moduli, where given.
    elastic: Vec<Option<ElasticMaterial<f64>>>,
    by_pair: HashMap<(usize, usize), (usize, &'s ContactSpec)>,
}

impl Laws<'_> {
    /// The smallest Rayleigh time of a sphere type with a Hertz contact
    /// (LIGGGHTS' `fix check/timestep/gran` criterion), none without one.
    pub(super) fn rayleigh(
        &self,
        types: &[TypeDef],
        pairs: &[ContactParams<f64>],
        walls: &[ContactParams<f64>],
    ) -> Option<f64> {
        let n = types.len();
        let hertz = |t: usize| {
            (0..n).any(|u| pairs.get(t * n + u).is_some_and(|p| p.y_eff > 0.0))
                || walls
                    .iter()
                    .skip(t)
                    .step_by(n.max(1))
                    .any(|p| p.y_eff > 0.0)
        };
        types
            .iter()
            .enumerate()
            .filter(|&(t, ty)| ty.shape == 0 && hertz(t))
            .filter_map(|(_, ty)| {
                let m = self.elastic.get(ty.material).copied()??;
                Some(rayleigh_time(ty.radius, ty.density, m))
            })
            .reduce(f64::min)
    }

    /// Both materials' moduli, where both have them.
    fn pair_moduli(
        &self,
        a: usize,
        b: usize,
    ) -> Option<(ElasticMaterial<f64>, ElasticMaterial<f64>)> {
        Some((
            self.elastic.get(a).copied()??,
            self.elastic.get(b).copied()??,
        ))
    }
}

impl Resolver<'_> {
    /// The material names, each once and none empty.
    pub(super) fn materials(&self, specs: &[MaterialSpec]) -> Result<Vec<String>> {
        let mut materials: Vec<String> = Vec::new();
        for (i, m) in specs.iter().enumerate() {
            if m.name.is_empty() {
                return Err(self.bad(format!("material[{i}].name"), "\"\"", "must not be empty"));
            }
            if materials.contains(&m.name) {
                return Err(self.bad(format!("material[{i}].name"), &m.name, "is defined twice"));
            }
            materials.push(m.name.clone());
        }
        Ok(materials)
    }

    /// The index of material `name`, which `field` gives.
    pub(super) fn material_id(
        &self,
        materials: &[String],
        field: String,
        name: &str,
    ) -> Result<usize> {
        materials.iter().position(|m| m == name).ok_or_else(|| {
            self.bad(
                field,
                format!("\"{name}\""),
                format!("no [[material]] has this name (known: {materials:?})"),
            )
        })
    }

    /// Each material's Young's modulus and Poisson's ratio, both or none.
    pub(super) fn elastic(
        &self,
        specs: &[MaterialSpec],
    ) -> Result<Vec<Option<ElasticMaterial<f64>>>> {
        specs
            .iter()
            .enumerate()
            .map(|(i, m)| match (m.youngs_modulus, m.poisson_ratio) {
                (None, None) => Ok(None),
                (Some(y), Some(nu)) => {
                    self.positive(&format!("material[{i}].youngs_modulus"), y)?;
                    if !(-1.0 < nu && nu < 0.5) {
                        return Err(self.bad(
                            format!("material[{i}].poisson_ratio"),
                            nu,
                            "must lie in (-1, 0.5)",
                        ));
                    }
                    Ok(Some(ElasticMaterial {
                        youngs: y,
                        poisson: nu,
                    }))
                }
                (Some(_), None) => Err(self.bad(
                    format!("material[{i}].poisson_ratio"),
                    "(missing)",
                    "give it with youngs_modulus",
                )),
                (None, Some(_)) => Err(self.bad(
                    format!("material[{i}].youngs_modulus"),
                    "(missing)",
                    "give it with poisson_ratio",
                )),
            })
            .collect()
    }

    /// Every `[[contact]]` checked, at most one per material pair.
    pub(super) fn laws<'s>(
        &self,
        materials: Vec<String>,
        elastic: Vec<Option<ElasticMaterial<f64>>>,
        specs: &'s [ContactSpec],
    ) -> Result<Laws<'s>> {
        let mut by_pair = HashMap::new();
        for (i, c) in specs.iter().enumerate() {
            let a = self.material_id(
                &materials,
                format!("contact[{i}].materials[0]"),
                &c.materials[0],
            )?;
            let b = self.material_id(
                &materials,
                format!("contact[{i}].materials[1]"),
                &c.materials[1],
            )?;
            self.check_contact(i, c)?;
            if c.hertz() {
                for (k, &m) in [a, b].iter().enumerate() {
                    if elastic.get(m).copied().flatten().is_none() {
                        return Err(self.bad(
                            format!("contact[{i}].materials[{k}]"),
                            format!("\"{}\"", materials[m]),
                            "normal = \"hertz\" needs this material's youngs_modulus and poisson_ratio",
                        ));
                    }
                }
            }
            let key = (a.min(b), a.max(b));
            if let Some((j, _)) = by_pair.insert(key, (i, c)) {
                return Err(self.bad(
                    format!("contact[{i}].materials"),
                    format!("{:?}", c.materials),
                    format!("this pair is already given by contact[{j}]"),
                ));
            }
        }
        Ok(Laws {
            materials,
            elastic,
            by_pair,
        })
    }

    /// One law's own values: stiffness, friction, and exactly one way of
    /// giving the normal damping, in its range.
    fn check_contact(&self, i: usize, c: &ContactSpec) -> Result<()> {
        self.check_normal(i, c)?;
        self.non_negative(&format!("contact[{i}].friction"), c.friction)?;
        if let Some(g) = c.tangential_damping {
            self.non_negative(&format!("contact[{i}].tangential_damping"), g)?;
        }
        self.check_history(i, c)?;
        let given = [
            c.restitution.is_some(),
            c.damping_ratio.is_some(),
            c.damping.is_some(),
        ]
        .iter()
        .filter(|x| **x)
        .count();
        if given != 1 {
            return Err(self.bad(
                format!("contact[{i}]"),
                format!("{:?}", c.materials),
                "give exactly one of restitution, damping_ratio or damping",
            ));
        }
        if let Some(e) = c.restitution {
            if !(e > 0.0 && e <= 1.0) {
                return Err(self.bad(format!("contact[{i}].restitution"), e, "must lie in (0, 1]"));
            }
        }
        if let Some(z) = c.damping_ratio {
            if !(0.0..1.0).contains(&z) {
                return Err(self.bad(
                    format!("contact[{i}].damping_ratio"),
                    z,
                    "must lie in [0, 1): an overdamped contact never rebounds",
                ));
            }
        }
        if let Some(eta) = c.damping {
            self.non_negative(&format!("contact[{i}].damping"), eta)?;
        }
        Ok(())
    }

    /// The normal law: linear with its stiffness, or Hertz without one
    /// (its stiffness follows from the moduli), with history and
    /// restitution or a damping ratio.
    fn check_normal(&self, i: usize, c: &ContactSpec) -> Result<()> {
        match c.normal.as_deref() {
            None | Some("linear") => match c.stiffness {
                Some(k) => self
                    .positive(&format!("contact[{i}].stiffness"), k)
                    .map(|_| ()),
                None => Err(self.bad(
                    format!("contact[{i}].stiffness"),
                    "(missing)",
                    "the linear law needs its normal stiffness K_N (N/m)",
                )),
            },
            Some("hertz") => {
                let field = |f: &str| format!("contact[{i}].{f}");
                if let Some(k) = c.stiffness {
                    return Err(self.bad(
                        field("stiffness"),
                        k,
                        "normal = \"hertz\" takes its stiffness from the materials' moduli",
                    ));
                }
                if !c.history() {
                    return Err(self.bad(
                        field("tangential"),
                        format!("{:?}", c.tangential.as_deref().unwrap_or("viscous")),
                        "normal = \"hertz\" runs with tangential = \"history\" (Mindlin's spring)",
                    ));
                }
                for (name, v) in [
                    ("damping", c.damping),
                    ("tangential_stiffness", c.tangential_stiffness),
                    ("tangential_damping", c.tangential_damping),
                ] {
                    if let Some(v) = v {
                        return Err(self.bad(
                            field(name),
                            v,
                            "normal = \"hertz\" sets it from the moduli and the restitution",
                        ));
                    }
                }
                Ok(())
            }
            Some(other) => Err(self.bad(
                format!("contact[{i}].normal"),
                format!("{other:?}"),
                "must be \"linear\" or \"hertz\"",
            )),
        }
    }

    /// The tangential law's name, and the fields only a spring has.
    fn check_history(&self, i: usize, c: &ContactSpec) -> Result<()> {
        if let Some(r) = &c.rolling {
            let field = format!("contact[{i}].rolling");
            if r != "cdt" && r != "epsd2" {
                return Err(self.bad(field, format!("{r:?}"), "must be \"cdt\" or \"epsd2\""));
            }
            if c.rolling_friction.is_none() {
                return Err(self.bad(field, format!("{r:?}"), "needs rolling_friction (mu_r)"));
            }
        }
        if let Some(t) = &c.tangential {
            if t != "viscous" && t != "history" {
                return Err(self.bad(
                    format!("contact[{i}].tangential"),
                    format!("{t:?}"),
                    "must be \"viscous\" (eq. 3, no memory) or \"history\" (a tangential spring)",
                ));
            }
        }
        for (name, value) in [
            ("tangential_stiffness", c.tangential_stiffness),
            ("rolling_friction", c.rolling_friction),
        ] {
            let Some(v) = value else { continue };
            let field = format!("contact[{i}].{name}");
            if !c.history() {
                return Err(self.bad(field, v, "needs tangential = \"history\""));
            }
            if name == "tangential_stiffness" {
                self.positive(&field, v)?;
            } else {
                self.non_negative(&field, v)?;
            }
        }
        Ok(())
    }

    /// The law between materials `a` and `b`, which `field` needs.
    fn law_for<'s>(
        &self,
        laws: &Laws<'s>,
        field: String,
        a: usize,
        b: usize,
    ) -> Result<(usize, &'s ContactSpec)> {
        laws.by_pair
            .get(&(a.min(b), a.max(b)))
            .copied()
            .ok_or_else(|| {
                self.bad(
                    field,
                    format!("[\"{}\", \"{}\"]", laws.materials[a], laws.materials[b]),
                    "no [[contact]] gives the law for this material pair",
                )
            })
    }

    /// Law `c` (entry `ci`) at effective mass `m_eff`; `r_roll`: the
    /// effective radius of a contact of spheres (with a sphere or a wall),
    /// none for one with a polyhedron; `elastic`: the two materials'
    /// moduli, for Hertz. `what` names the pair for messages.
    fn contact_params(
        &self,
        ci: usize,
        c: &ContactSpec,
        m_eff: f64,
        r_roll: Option<f64>,
        elastic: Option<(ElasticMaterial<f64>, ElasticMaterial<f64>)>,
        what: &str,
    ) -> Result<ContactParams<f64>> {
        if c.hertz() && r_roll.is_none() {
            return Err(self.bad(
                format!("contact[{ci}].normal"),
                "\"hertz\"",
                format!("{what}: Hertz's law is for spheres, and this pair has a polyhedron"),
            ));
        }
        let zeta = match (c.restitution, c.damping_ratio, c.damping) {
            (Some(e), _, _) => closed_form::damping_ratio_from_restitution(e),
            (_, Some(z), _) => z,
            (_, _, Some(eta)) => closed_form::damping_ratio(eta, c.kn(), m_eff),
            _ => 0.0,
        };
        if zeta >= 1.0 {
            return Err(self.bad(
                format!("contact[{ci}].damping"),
                c.damping.unwrap_or(f64::NAN),
                format!("gives damping ratio {zeta:.3} >= 1 for effective mass {m_eff:.3e} kg: overdamped"),
            ));
        }
        if let (true, Some((a, b)), Some(r)) = (c.hertz(), elastic, r_roll) {
            return Ok(ContactParams {
                mu: c.friction,
                roll_mu: c.rolling_friction.unwrap_or(0.0),
                rolling: c.rolling_model(),
                r_roll: r,
                y_eff: effective_youngs(a, b),
                g_eff: effective_shear(a, b),
                m_eff,
                zeta,
                ..ContactParams::default()
            });
        }
        let kn = c.kn();
        let eta = closed_form::damping_coefficient(zeta, kn, m_eff);
        if c.history() {
            let roll_mu = r_roll.and(c.rolling_friction).unwrap_or(0.0);
            return Ok(ContactParams {
                kn,
                eta,
                mu: c.friction,
                gamma: c.tangential_damping.unwrap_or(GAMMAT_OVER_ETA * eta),
                kt: c.tangential_stiffness.unwrap_or(KT_OVER_KN * kn),
                roll_mu,
                rolling: c.rolling_model(),
                r_roll: if roll_mu > 0.0 {
                    r_roll.unwrap_or(0.0)
                } else {
                    0.0
                },
                ..ContactParams::default()
            });
        }
        Ok(ContactParams {
            kn,
            eta,
            mu: c.friction,
            // Default: critical damping of the pair, so the regularised
            // Coulomb law of eq. 3 reaches mu F_N at slip speeds of order
            // mu delta w0, far below those of flow.
            gamma: c.tangential_damping.unwrap_or(2.0 * (kn * m_eff).sqrt()),
            ..ContactParams::default()
        })
    }

    /// Type-type parameters, `n_types^2`, row-major.
    pub(super) fn pair_params(
        &self,
        laws: &Laws,
        types: &[TypeDef],
    ) -> Result<Vec<ContactParams<f64>>> {
        let n_types = types.len();
        let mut pair_params = vec![ContactParams::<f64>::default(); n_types * n_types];
        for a in 0..n_types {
            for b in 0..n_types {
                let what = format!("particle_type[{a}] x particle_type[{b}]");
                let (ta, tb) = (&types[a], &types[b]);
                let (ci, c) = self.law_for(laws, what.clone(), ta.material, tb.material)?;
                let m_eff = closed_form::effective_mass(ta.mass, tb.mass);
                let r_roll = (ta.shape == 0 && tb.shape == 0)
                    .then(|| ta.radius * tb.radius / (ta.radius + tb.radius));
                let elastic = laws.pair_moduli(ta.material, tb.material);
                let p = self.contact_params(ci, c, m_eff, r_roll, elastic, &what)?;
                self.check_law(ci, &what, &p)?;
                pair_params[a * n_types + b] = p;
            }
        }
        Ok(pair_params)
    }

    /// Wall-type parameters, a row of `n_types` per plane, then per mesh.
    pub(super) fn wall_params(
        &self,
        laws: &Laws,
        types: &[TypeDef],
        walls: &[WallPlane],
        meshes: &[MeshWall],
    ) -> Result<Vec<ContactParams<f64>>> {
        let mut wall_params = Vec::with_capacity((walls.len() + meshes.len()) * types.len());
        let wall_rows: Vec<(String, usize)> = walls
            .iter()
            .map(|w| (format!("wall[{}]", w.wall_index), w.material))
            .chain(
                meshes
                    .iter()
                    .map(|m| (format!("wall `{}`", m.name), m.material)),
            )
            .collect();
        for (what, material) in &wall_rows {
            for (t, ty) in types.iter().enumerate() {
                let what = format!("{what} x particle_type[{t}]");
                let (ci, c) = self.law_for(laws, what.clone(), *material, ty.material)?;
                let r_roll = (ty.shape == 0).then_some(ty.radius);
                let elastic = laws.pair_moduli(*material, ty.material);
                let p = self.contact_params(ci, c, ty.mass, r_roll, elastic, &what)?;
                self.check_law(ci, &what, &p)?;
                wall_params.push(p);
            }
        }
        Ok(wall_params)
    }
}

/// Sets each linear law's dashpot between spheres, and between a sphere
/// and a wall (a row of `wall_params` per plane, then per mesh), to the
/// damping ratio at which the integrator's collision at step `dt`
/// rebounds as the law's ratio does in continuous time
/// ([`closed_form::stepped_damping_ratio`]): the contacts whose beginning
/// and end the kernels resolve within a step, so that what is left of
/// the step's error is this smooth one (docs/physics.md, "Contacts that
/// begin and end inside a step"). Hertz's law and the contacts of
/// polyhedra keep theirs.
pub(super) fn step_dashpots(
    pair_params: &mut [ContactParams<f64>],
    wall_params: &mut [ContactParams<f64>],
    types: &[TypeDef],
    dt: f64,
) {
    let stepped = |p: &mut ContactParams<f64>, m_eff: f64| {
        if p.y_eff > 0.0 || !(p.eta > 0.0 && p.kn > 0.0) {
            return;
        }
        let zeta = closed_form::damping_ratio(p.eta, p.kn, m_eff);
        let h = dt * (p.kn / m_eff).sqrt();
        let z = closed_form::stepped_damping_ratio(zeta, h);
        p.eta = closed_form::damping_coefficient(z, p.kn, m_eff);
    };
    let n = types.len().max(1);
    for (row, ta) in pair_params
        .chunks_mut(n)
        .zip(types)
        .filter(|(_, t)| t.shape == 0)
    {
        for (p, tb) in row.iter_mut().zip(types).filter(|(_, t)| t.shape == 0) {
            stepped(p, closed_form::effective_mass(ta.mass, tb.mass));
        }
    }
    for row in wall_params.chunks_mut(n) {
        for (p, t) in row.iter_mut().zip(types).filter(|(_, t)| t.shape == 0) {
            stepped(p, t.mass);
        }
    }
}
