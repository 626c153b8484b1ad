//! The check that no particle starts behind or inside a wall, plane or
//! mesh. Overlaps between particles need the grid and are checked later,
//! in [`crate::engine::sim`].

use blaze_kernels::forces::MeshView;
use blaze_kernels::params::Plane;
use blaze_kernels::query::{
    contact_polyhedron_plane, contact_polyhedron_triangle, contact_sphere_plane,
    contact_sphere_triangle, Pose,
};
use blaze_kernels::shape::ConvexShape;
use blaze_kernels::Rotation;

use super::particles::Placed;
use super::{fmt3, Resolver};
use crate::engine::model::{ParticleInit, TypeDef, WallPlane};
use crate::error::{Error, Result};
use crate::scene::mesh::{MeshGrid, MeshWall};
use crate::scene::shapes::ConvexHull;

impl Resolver<'_> {
    /// The field that names particle `idx`: its block and its place there.
    fn particle_field(&self, placed: &Placed, idx: usize) -> String {
        let (block, k) = placed.origin_of[idx];
        format!("particles[{block}] (particle {k} of the block, id {idx})")
    }

    /// None may start behind or inside a plane, by the kernels' own
    /// contact tests, so the check and the physics cannot disagree.
    pub(super) fn clear_of_planes(
        &self,
        placed: &Placed,
        types: &[TypeDef],
        shapes: &[ConvexHull],
        walls: &[WallPlane],
    ) -> Result<()> {
        let kshapes: Vec<ConvexShape<f64>> = shapes.iter().map(|h| h.to_kernel()).collect();
        let planes: Vec<Plane<f64>> = walls.iter().map(|w| w.to_kernel()).collect();
        for (idx, p) in placed.particles.iter().enumerate() {
            let ty = &types[p.ptype as usize];
            let pose = pose_of(p);
            for (w, plane) in walls.iter().zip(&planes) {
                let touches = if ty.shape == 0 {
                    contact_sphere_plane(pose.pos, ty.radius, plane, 0.0).is_some()
                } else {
                    kshapes
                        .get(ty.shape as usize - 1)
                        .is_some_and(|sh| contact_polyhedron_plane(sh, &pose, plane).is_some())
                };
                if touches {
                    return Err(self.behind_plane(placed, idx, ty, w));
                }
            }
        }
        Ok(())
    }

    /// Particle `idx` starts behind or inside plane `w`: the message gives
    /// its centre's distance to the plane.
    fn behind_plane(&self, placed: &Placed, idx: usize, ty: &TypeDef, w: &WallPlane) -> Error {
        let p = &placed.particles[idx];
        let r = ty.radius;
        let d: f64 = (0..3).map(|k| (p.pos[k] - w.point[k]) * w.normal[k]).sum();
        let what = if d < 0.0 {
            "lies outside the world, behind"
        } else {
            "overlaps"
        };
        self.bad(
            self.particle_field(placed, idx),
            format!("position {}", fmt3(p.pos)),
            format!(
                "{what} wall `{}` (distance {d:.4e} m, radius {r:.4e} m)",
                w.name
            ),
        )
    }

    /// None may start touching a mesh wall, by the kernels' own contact
    /// tests over the walls' grid.
    pub(super) fn clear_of_meshes(
        &self,
        placed: &Placed,
        types: &[TypeDef],
        shapes: &[ConvexHull],
        meshes: &[MeshWall],
        mesh: &MeshGrid,
    ) -> Result<()> {
        if meshes.is_empty() {
            return Ok(());
        }
        let view = MeshView {
            triangles: &mesh.triangles,
            grid: mesh.grid,
            cells: &mesh.cells,
            items: &mesh.items,
        };
        let kshapes: Vec<ConvexShape<f64>> = shapes.iter().map(|h| h.to_kernel()).collect();
        for (idx, p) in placed.particles.iter().enumerate() {
            let ty = &types[p.ptype as usize];
            let pose = pose_of(p);
            let pos = pose.pos;
            for &t in view.near(pos) {
                let tri = &mesh.triangles[t as usize];
                let mut hit = false;
                if ty.shape == 0 {
                    hit = contact_sphere_triangle(pos, ty.radius, tri, 0.0).is_some();
                } else if let Some(sh) = kshapes.get(ty.shape as usize - 1) {
                    contact_polyhedron_triangle(sh, &pose, tri, |_, _| hit = true);
                }
                if hit {
                    let wall = meshes
                        .iter()
                        .find(|m| m.wall_index == tri.wall as usize)
                        .map(|m| m.name.as_str())
                        .unwrap_or("?");
                    return Err(self.bad(
                        self.particle_field(placed, idx),
                        format!("position {}", fmt3(p.pos)),
                        format!("overlaps mesh wall `{wall}` (triangle {t})"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A particle's initial pose, as the kernels take it.
fn pose_of(p: &ParticleInit) -> Pose<f64> {
    let [w, x, y, z] = p.orientation;
    Pose {
        pos: glam::DVec3::from_array(p.pos),
        rot: glam::DQuat::from_wxyz(w, x, y, z),
    }
}
