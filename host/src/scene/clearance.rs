//! The check that no particle starts behind or inside a wall, plane or
//! mesh. Overlaps between particles need the grid and are checked later,
//! in [`crate::engine::sim`].

use blaze_kernels::forces::MeshView;
use blaze_kernels::query::{contact_polyhedron_triangle, contact_sphere_triangle, Pose};
use blaze_kernels::shape::ConvexShape;
use blaze_kernels::Rotation;

use super::particles::Placed;
use super::{fmt3, Resolver};
use crate::engine::model::{TypeDef, WallPlane};
use crate::error::Result;
use crate::scene::mesh::{MeshGrid, MeshWall};
use crate::scene::shapes::ConvexHull;

impl Resolver<'_> {
    /// The field that names particle `idx`: its block and its place there.
    fn particle_field(&self, placed: &Placed, idx: usize) -> String {
        let (block, k) = placed.origin_of[idx];
        format!("particles[{block}] (particle {k} of the block, id {idx})")
    }

    /// None may start behind or inside a plane.
    pub(super) fn clear_of_planes(
        &self,
        placed: &Placed,
        types: &[TypeDef],
        shapes: &[ConvexHull],
        walls: &[WallPlane],
    ) -> Result<()> {
        for (idx, p) in placed.particles.iter().enumerate() {
            let ty = &types[p.ptype as usize];
            let r = ty.radius;
            for w in walls {
                let d: f64 = (0..3).map(|k| (p.pos[k] - w.point[k]) * w.normal[k]).sum();
                // A polyhedron's reach towards the wall is its lowest vertex.
                let reach = if ty.shape == 0 {
                    r
                } else {
                    let q = p.orientation;
                    let rot = glam::DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
                    let n = glam::DVec3::from_array(w.normal);
                    shapes[ty.shape as usize - 1]
                        .vertices
                        .iter()
                        .map(|v| -n.dot(rot * glam::DVec3::from_array(*v)))
                        .fold(f64::NEG_INFINITY, f64::max)
                };
                if d < reach {
                    let what = if d < 0.0 {
                        "lies outside the world, behind"
                    } else {
                        "overlaps"
                    };
                    return Err(self.bad(
                        self.particle_field(placed, idx),
                        format!("position {}", fmt3(p.pos)),
                        format!(
                            "{what} wall `{}` (distance {d:.4e} m, radius {r:.4e} m)",
                            w.name
                        ),
                    ));
                }
            }
        }
        Ok(())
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
            let pos = glam::DVec3::from_array(p.pos);
            let [w, x, y, z] = p.orientation;
            let pose = Pose {
                pos,
                rot: glam::DQuat::from_wxyz(w, x, y, z),
            };
            for &t in view.near(pos) {
                let tri = &mesh.triangles[t as usize];
                let mut hit = false;
                if ty.shape == 0 {
                    hit = contact_sphere_triangle(pos, ty.radius, tri).is_some();
                } else if let Some(sh) = kshapes.get(ty.shape as usize - 1) {
                    contact_polyhedron_triangle(sh, &pose, tri, |_| hit = true);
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
