//! The `[[particles]]` section: blocks placed on a grid (with seeded jitter
//! and random orientations) or listed one by one, and the turn of each
//! polyhedron's orientation into its type's principal frame.

use serde::Deserialize;

use super::Resolver;
use crate::engine::model::{ParticleInit, TypeDef};
use crate::error::Result;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PlacementSpec {
    #[serde(rename = "type")]
    type_name: String,
    grid: Option<GridPlacement>,
    list: Option<Vec<ListEntry>>,
    count: Option<u64>,
    #[serde(default)]
    velocity: [f64; 3],
    #[serde(default)]
    angular_velocity: [f64; 3],
    #[serde(default = "identity_quat")]
    orientation: [f64; 4],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridPlacement {
    origin: [f64; 3],
    spacing: SpacingSpec,
    counts: [u64; 3],
    #[serde(default)]
    jitter: f64,
    #[serde(default = "default_seed")]
    seed: u64,
    #[serde(default)]
    velocity_jitter: f64,
    /// Each particle turned at random (uniformly over rotations), after
    /// the placement's `orientation`.
    #[serde(default)]
    random_orientation: bool,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum SpacingSpec {
    Uniform(f64),
    PerAxis([f64; 3]),
}

fn default_seed() -> u64 {
    1
}
fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ListEntry {
    position: [f64; 3],
    velocity: Option<[f64; 3]>,
    angular_velocity: Option<[f64; 3]>,
    orientation: Option<[f64; 4]>,
}

/// Largest particle count a scene may hold: indices are 32-bit.
const MAX_PARTICLES: u64 = u32::MAX as u64 / 2;

/// The particles placed so far, and for each the block it came from and
/// its index in that block, for messages.
#[derive(Default)]
pub(super) struct Placed {
    pub(super) particles: Vec<ParticleInit>,
    pub(super) origin_of: Vec<(usize, u64)>,
}

/// What every particle of a block starts with unless its entry says
/// otherwise.
struct Block {
    pi: usize,
    ptype: u32,
    vel: [f64; 3],
    angvel: [f64; 3],
    orientation: [f64; 4],
}

impl Resolver<'_> {
    /// Every block placed, in the scene's order; at least one particle.
    pub(super) fn particles(&self, specs: &[PlacementSpec], types: &[TypeDef]) -> Result<Placed> {
        let total = self.total_count(specs)?;
        crate::engine::memory::check_placement(self.file, total)?;
        let mut placed = Placed::default();
        let reserve = usize::try_from(total).unwrap_or(0);
        placed.particles.reserve_exact(reserve);
        placed.origin_of.reserve_exact(reserve);
        for (pi, p) in specs.iter().enumerate() {
            let field = |f: &str| format!("particles[{pi}].{f}");
            let ptype = types
                .iter()
                .position(|t| t.name == p.type_name)
                .ok_or_else(|| {
                    self.bad(
                        field("type"),
                        format!("\"{}\"", p.type_name),
                        format!(
                            "no [[particle_type]] has this name (known: {:?})",
                            types.iter().map(|t| &t.name).collect::<Vec<_>>()
                        ),
                    )
                })? as u32;
            let block = Block {
                pi,
                ptype,
                vel: self.finite3(&field("velocity"), p.velocity)?,
                angvel: self.finite3(&field("angular_velocity"), p.angular_velocity)?,
                orientation: self.unit_quat(&field("orientation"), p.orientation)?,
            };
            match (&p.grid, &p.list) {
                (Some(g), None) => {
                    let radius = types[ptype as usize].radius;
                    self.grid_block(&block, p, g, radius, &mut placed)?
                }
                (None, Some(list)) => self.list_block(&block, p, list, &mut placed)?,
                _ => {
                    return Err(self.bad(
                        format!("particles[{pi}]"),
                        format!("type = \"{}\"", p.type_name),
                        "give exactly one of grid or list",
                    ))
                }
            }
        }
        if placed.particles.is_empty() {
            return Err(self.bad(
                "particles",
                "[]",
                "a scene needs at least one [[particles]] block",
            ));
        }
        Ok(placed)
    }

    /// How many particles the blocks place in all, checked against the
    /// cap before any is placed (a list's entries are already in memory).
    fn total_count(&self, specs: &[PlacementSpec]) -> Result<u64> {
        let mut total = 0u64;
        for (pi, p) in specs.iter().enumerate() {
            let n = match (&p.grid, &p.list) {
                (Some(g), None) => self.grid_count(pi, p, g, total)?,
                (None, Some(list)) => list.len() as u64,
                // Refused with its message when the block is placed.
                _ => 0,
            };
            total = total.saturating_add(n);
            if total > MAX_PARTICLES {
                return Err(self.bad(
                    format!("particles[{pi}]"),
                    format!("{n} particles"),
                    format!("more than {MAX_PARTICLES} particles in all"),
                ));
            }
        }
        Ok(total)
    }

    /// A grid block: `count` points (all by default) filled x first, then
    /// y, then z.
    fn grid_block(
        &self,
        b: &Block,
        p: &PlacementSpec,
        g: &GridPlacement,
        radius: f64,
        placed: &mut Placed,
    ) -> Result<()> {
        let pi = b.pi;
        let field = |f: &str| format!("particles[{pi}].{f}");
        let origin = self.finite3(&field("grid.origin"), g.origin)?;
        let spacing = match g.spacing {
            SpacingSpec::Uniform(d) => [d; 3],
            SpacingSpec::PerAxis(d) => d,
        };
        for (k, d) in spacing.iter().enumerate() {
            self.positive(&format!("particles[{pi}].grid.spacing[{k}]"), *d)?;
        }
        if !(0.0..=1.0).contains(&g.jitter) {
            return Err(self.bad(
                field("grid.jitter"),
                g.jitter,
                "must lie in [0, 1] (a fraction of the free gap)",
            ));
        }
        let count = self.grid_count(pi, p, g, placed.particles.len() as u64)?;
        let vj = self.non_negative(&field("grid.velocity_jitter"), g.velocity_jitter)?;
        let mut rng = SplitMix64(g.seed);
        let mut n = 0u64;
        'fill: for iz in 0..g.counts[2] {
            for iy in 0..g.counts[1] {
                for ix in 0..g.counts[0] {
                    if n == count {
                        break 'fill;
                    }
                    let idx = [ix, iy, iz];
                    let mut pos = [0.0; 3];
                    for k in 0..3 {
                        // Jitter stays inside the free gap, so a grid
                        // that starts without overlaps keeps none.
                        let gap = (spacing[k] - 2.0 * radius).max(0.0);
                        let off = g.jitter * gap * 0.5 * (2.0 * rng.next_f64() - 1.0);
                        pos[k] = origin[k] + spacing[k] * idx[k] as f64 + off;
                    }
                    let mut v = b.vel;
                    if vj > 0.0 {
                        for c in v.iter_mut() {
                            *c += vj * (2.0 * rng.next_f64() - 1.0);
                        }
                    }
                    let orientation = if g.random_orientation {
                        random_rotation(&mut rng, b.orientation)
                    } else {
                        b.orientation
                    };
                    placed.particles.push(ParticleInit {
                        ptype: b.ptype,
                        pos,
                        vel: v,
                        orientation,
                        angvel: b.angvel,
                    });
                    placed.origin_of.push((pi, n));
                    n += 1;
                }
            }
        }
        Ok(())
    }

    /// How many of a grid's points a block fills, with `before` particles
    /// placed by the blocks ahead of it.
    fn grid_count(
        &self,
        pi: usize,
        p: &PlacementSpec,
        g: &GridPlacement,
        before: u64,
    ) -> Result<u64> {
        let field = |f: &str| format!("particles[{pi}].{f}");
        let Some(total) = g.counts.iter().try_fold(1u64, |acc, &c| acc.checked_mul(c)) else {
            return Err(self.bad(
                field("grid.counts"),
                format!("{:?}", g.counts),
                format!("more than {MAX_PARTICLES} particles (the product exceeds 2^64)"),
            ));
        };
        if total == 0 {
            return Err(self.bad(
                field("grid.counts"),
                format!("{:?}", g.counts),
                "every count must be at least 1",
            ));
        }
        let count = p.count.unwrap_or(total);
        if count > total || count == 0 {
            return Err(self.bad(
                field("count"),
                count,
                format!("must lie in 1..={total}, the grid's {:?} points", g.counts),
            ));
        }
        if before.checked_add(count).is_none_or(|n| n > MAX_PARTICLES) {
            return Err(self.bad(
                field("count"),
                count,
                format!("more than {MAX_PARTICLES} particles in all"),
            ));
        }
        Ok(count)
    }

    /// A listed block: each entry's own values where it gives them, else
    /// the block's.
    fn list_block(
        &self,
        b: &Block,
        p: &PlacementSpec,
        list: &[ListEntry],
        placed: &mut Placed,
    ) -> Result<()> {
        let pi = b.pi;
        if p.count.is_some() {
            return Err(self.bad(
                format!("particles[{pi}].count"),
                p.count.unwrap_or(0),
                "count belongs to grid placement",
            ));
        }
        if list.is_empty() {
            return Err(self.bad(
                format!("particles[{pi}].list"),
                "[]",
                "must hold at least one particle",
            ));
        }
        for (k, e) in list.iter().enumerate() {
            let f = |x: &str| format!("particles[{pi}].list[{k}].{x}");
            placed.particles.push(ParticleInit {
                ptype: b.ptype,
                pos: self.finite3(&f("position"), e.position)?,
                vel: self.finite3(&f("velocity"), e.velocity.unwrap_or(b.vel))?,
                orientation: self
                    .unit_quat(&f("orientation"), e.orientation.unwrap_or(b.orientation))?,
                angvel: self.finite3(
                    &f("angular_velocity"),
                    e.angular_velocity.unwrap_or(b.angvel),
                )?,
            });
            placed.origin_of.push((pi, k as u64));
        }
        Ok(())
    }
}

/// `orientation` turns the shape as the scene gives it; the engine carries
/// the principal frame's, so each polyhedron's turns on by its type's
/// rotation from the principal frame to the shape's own.
pub(super) fn to_principal_frames(particles: &mut [ParticleInit], principal: &[(usize, [f64; 4])]) {
    for p in particles.iter_mut() {
        if let Some((_, r)) = principal.iter().find(|(t, _)| *t == p.ptype as usize) {
            let q = |a: [f64; 4]| glam::DQuat::from_xyzw(a[1], a[2], a[3], a[0]);
            let c = (q(p.orientation) * q(*r)).normalize();
            p.orientation = [c.w, c.x, c.y, c.z];
        }
    }
}

/// Deterministic jitter source (SplitMix64), so a seed reproduces a scene
/// on any machine.
pub struct SplitMix64(pub u64);

/// A rotation uniform over SO(3) (Shoemake's method), applied after `then`
/// (both w-x-y-z).
fn random_rotation(rng: &mut SplitMix64, then: [f64; 4]) -> [f64; 4] {
    let (u1, u2, u3) = (rng.next_f64(), rng.next_f64(), rng.next_f64());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let r = glam::DQuat::from_xyzw(
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    );
    let t = glam::DQuat::from_xyzw(then[1], then[2], then[3], then[0]);
    let q = (r * t).normalize();
    [q.w, q.x, q.y, q.z]
}

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
