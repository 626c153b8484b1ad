//! The `[grid]` section: the cell size (at least the largest bounding
//! diameter, plus the skin), the neighbour list's skin and rebuild rule,
//! and the domain, given or taken from the walls, the meshes, the
//! discharge plane and the initial particles.

use serde::Deserialize;

use super::walls::WallSpec;
use super::{fmt3, Resolver};
use crate::engine::model::{
    least_cell_size, Discharge, NeighbourList, ParticleInit, Rebuild, TypeDef, WallPlane,
};
use crate::error::Result;
use crate::scene::mesh::MeshWall;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GridSpec {
    cell_size: Option<f64>,
    /// The neighbour list's skin (m); 0 or absent: no list.
    skin: Option<f64>,
    /// `displacement` (default) or `interval`.
    rebuild: Option<String>,
    domain_min: Option<[f64; 3]>,
    domain_max: Option<[f64; 3]>,
}

/// What a domain the scene does not give is taken around.
pub(super) struct Extent<'a> {
    pub(super) particles: &'a [ParticleInit],
    pub(super) walls: &'a [WallPlane],
    pub(super) wall_specs: &'a [WallSpec],
    pub(super) meshes: &'a [MeshWall],
    pub(super) discharge: Option<Discharge>,
}

impl Resolver<'_> {
    /// The neighbour list: its skin (0: none) and rebuild rule.
    pub(super) fn neighbours(&self, grid: &GridSpec) -> Result<NeighbourList> {
        let skin = match grid.skin {
            None => 0.0,
            Some(x) => self.non_negative("grid.skin", x)?,
        };
        let rebuild =
            match grid.rebuild.as_deref() {
                None | Some("displacement") => Rebuild::Displacement,
                Some("interval") => Rebuild::Interval,
                Some(other) => return Err(self.bad(
                    "grid.rebuild",
                    format!("{other:?}"),
                    "expected \"displacement\" (once a particle has moved 0.45 of the skin) or \
                     \"interval\" (every simulation.sort_interval steps)",
                )),
            };
        if grid.rebuild.is_some() && skin == 0.0 {
            return Err(self.bad(
                "grid.rebuild",
                format!("{:?}", grid.rebuild.as_deref().unwrap_or_default()),
                "applies to a neighbour list: set grid.skin too",
            ));
        }
        Ok(NeighbourList { skin, rebuild })
    }

    /// The cell size, by default the largest bounding diameter plus the
    /// skin: a row reaches that far, and the 27 cells must hold it.
    pub(super) fn cell_size(&self, grid: &GridSpec, types: &[TypeDef], skin: f64) -> Result<f64> {
        let least = least_cell_size(types, skin);
        match grid.cell_size {
            Some(c) => {
                let c = self.positive("grid.cell_size", c)?;
                if c < least {
                    return Err(self.bad(
                        "grid.cell_size",
                        c,
                        format!(
                            "must be at least the largest bounding diameter{} {least:.4e} m",
                            if skin > 0.0 { " plus grid.skin" } else { "" }
                        ),
                    ));
                }
                Ok(c)
            }
            None => Ok(least),
        }
    }

    /// The domain: both corners given, or neither.
    pub(super) fn domain(
        &self,
        grid: &GridSpec,
        extent: &Extent,
        cell_size: f64,
    ) -> Result<([f64; 3], [f64; 3])> {
        match (grid.domain_min, grid.domain_max) {
            (Some(lo), Some(hi)) => {
                let lo = self.finite3("grid.domain_min", lo)?;
                let hi = self.finite3("grid.domain_max", hi)?;
                if !(0..3).all(|k| lo[k] < hi[k]) {
                    return Err(self.bad(
                        "grid.domain_max",
                        fmt3(hi),
                        "must exceed domain_min on every axis",
                    ));
                }
                Ok((lo, hi))
            }
            (None, None) => {
                let extra: Vec<[f64; 3]> = extent
                    .meshes
                    .iter()
                    .flat_map(|m| m.triangles.iter().flatten().copied())
                    .chain(extent.discharge.iter().map(|d| {
                        let p = extent.particles.first().map(|p| p.pos).unwrap_or([0.0; 3]);
                        [p[0], p[1], d.z - cell_size]
                    }))
                    .collect();
                Ok(default_domain(
                    extent.particles,
                    extent.walls,
                    extent.wall_specs,
                    &extra,
                    cell_size,
                ))
            }
            _ => Err(self.bad(
                "grid",
                "domain",
                "give both domain_min and domain_max, or neither",
            )),
        }
    }
}

/// The grid domain when a scene does not give one: the boxes' extents and
/// the initial particles, padded by two cells. Particles that leave it are
/// clamped into border cells, which costs time but loses no contact.
fn default_domain(
    particles: &[ParticleInit],
    walls: &[WallPlane],
    specs: &[WallSpec],
    extra: &[[f64; 3]],
    cell: f64,
) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in extra {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    for p in particles {
        for k in 0..3 {
            lo[k] = lo[k].min(p.pos[k]);
            hi[k] = hi[k].max(p.pos[k]);
        }
    }
    for w in walls {
        if let Some(spec) = specs.get(w.wall_index) {
            if let (Some(min), Some(max)) = (spec.min, spec.max) {
                for k in 0..3 {
                    lo[k] = lo[k].min(min[k]);
                    hi[k] = hi[k].max(max[k]);
                }
            }
        }
    }
    for k in 0..3 {
        lo[k] -= 2.0 * cell;
        hi[k] += 2.0 * cell;
    }
    (lo, hi)
}
