//! The `[[particle_type]]` section: spheres, boxes, the built-in polyhedra
//! and mesh files, each polyhedron's hull turned into its principal frame
//! with its mass properties.

use serde::Deserialize;

use super::Resolver;
use crate::engine::model::TypeDef;
use crate::error::Result;
use crate::scene::shapes::{builtin, ConvexHull, HullError};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TypeSpec {
    name: String,
    shape: String,
    radius: Option<f64>,
    half_extents: Option<[f64; 3]>,
    file: Option<String>,
    scale: Option<f64>,
    density: f64,
    material: String,
}

/// The particle types and the polyhedral shapes some of them are.
pub(super) struct Types {
    pub(super) types: Vec<TypeDef>,
    /// Polyhedra in their principal body frames.
    pub(super) shapes: Vec<ConvexHull>,
    /// (type index, rotation from the principal frame to the shape's own).
    pub(super) principal: Vec<(usize, [f64; 4])>,
}

impl Resolver<'_> {
    /// Every type, in the scene's order; at least one, each name once.
    pub(super) fn particle_types(&self, specs: &[TypeSpec], materials: &[String]) -> Result<Types> {
        if specs.is_empty() {
            return Err(self.bad(
                "particle_type",
                "[]",
                "a scene needs at least one [[particle_type]]",
            ));
        }
        let mut out = Types {
            types: Vec::new(),
            shapes: Vec::new(),
            principal: Vec::new(),
        };
        for (i, t) in specs.iter().enumerate() {
            if out.types.iter().any(|u| u.name == t.name) {
                return Err(self.bad(
                    format!("particle_type[{i}].name"),
                    &t.name,
                    "is defined twice",
                ));
            }
            let density = self.positive(&format!("particle_type[{i}].density"), t.density)?;
            let material = self.material_id(
                materials,
                format!("particle_type[{i}].material"),
                &t.material,
            )?;
            let Some(points) = self.shape_points(i, t)? else {
                let radius = self.type_radius(i, t)?;
                let def = TypeDef::sphere(t.name.clone(), radius, density, material);
                self.check_type(i, &def)?;
                out.types.push(def);
                continue;
            };
            let hull = self.hull(i, t, &points)?;
            let (body, moments, to_shape) = hull.to_principal_frame_with_rotation();
            let def = TypeDef::polyhedron(
                t.name.clone(),
                &body,
                moments,
                density,
                material,
                out.shapes.len(),
            );
            self.check_type(i, &def)?;
            out.principal.push((out.types.len(), to_shape));
            out.types.push(def);
            out.shapes.push(body);
        }
        Ok(out)
    }

    /// The radius a sphere or a built-in polyhedron needs (its bounding
    /// radius).
    fn type_radius(&self, i: usize, t: &TypeSpec) -> Result<f64> {
        let field = format!("particle_type[{i}].radius");
        let r = t.radius.ok_or_else(|| {
            self.bad(
                field.clone(),
                "missing",
                format!("shape \"{}\" needs a radius (its bounding radius)", t.shape),
            )
        })?;
        self.positive(&field, r)
    }

    /// A polyhedron's points in the shape's own frame; `None` for a sphere.
    fn shape_points(&self, i: usize, t: &TypeSpec) -> Result<Option<Vec<[f64; 3]>>> {
        let field = |f: &str| format!("particle_type[{i}].{f}");
        let points = match t.shape.as_str() {
            "sphere" => return Ok(None),
            "box" => {
                let h = t.half_extents.ok_or_else(|| {
                    self.bad(
                        field("half_extents"),
                        "missing",
                        "a box needs half_extents = [a, b, c]",
                    )
                })?;
                for (k, v) in h.iter().enumerate() {
                    self.positive(&format!("particle_type[{i}].half_extents[{k}]"), *v)?;
                }
                builtin::cuboid(h[0], h[1], h[2])
            }
            "mesh" => {
                let file = t.file.as_ref().ok_or_else(|| {
                    self.bad(
                        field("file"),
                        "missing",
                        "a mesh shape needs file = \"path.obj|.stl\"",
                    )
                })?;
                let path = self.base_dir.join(file);
                let scale = self.positive(&field("scale"), t.scale.unwrap_or(1.0))?;
                let pts = crate::scene::meshio::read_points(&path)
                    .map_err(|e| self.bad(field("file"), format!("\"{}\"", path.display()), e))?;
                pts.into_iter().map(|p| p.map(|c| c * scale)).collect()
            }
            name => {
                let pts = builtin::by_name(name).ok_or_else(|| {
                    self.bad(
                        field("shape"),
                        format!("\"{name}\""),
                        format!(
                            "unknown shape (known: \"sphere\", \"box\", \"mesh\", {})",
                            builtin::NAMES.map(|n| format!("\"{n}\"")).join(", ")
                        ),
                    )
                })?;
                let r = self.type_radius(i, t)?;
                pts.into_iter().map(|p| p.map(|c| c * r)).collect()
            }
        };
        Ok(Some(points))
    }

    /// The convex hull of a type's points, or why there is none, named by
    /// the file or the shape it came from.
    fn hull(&self, i: usize, t: &TypeSpec, points: &[[f64; 3]]) -> Result<ConvexHull> {
        ConvexHull::from_points(points).map_err(|e| {
            let (field, value) = match (&e, &t.file, t.radius, t.half_extents) {
                // Out of scale: the size that scaled the points is at fault.
                (HullError::Scale(_), None, Some(r), _) => ("radius", format!("{r:?}")),
                (HullError::Scale(_), None, _, Some(h)) => ("half_extents", format!("{h:?}")),
                (_, Some(f), _, _) => ("file", format!("\"{f}\"")),
                _ => ("shape", format!("\"{}\"", t.shape)),
            };
            self.bad(format!("particle_type[{i}].{field}"), value, e.to_string())
        })
    }
}
