//! What a viewer is told once, at connect: the particle types, their
//! shapes as vertex and face lists, the mesh walls and gates, the domain.
//! The page builds its instanced meshes from it; frames then carry only
//! what moves.

use serde::Serialize;

use crate::engine::model::Model;
use crate::view::command::CommandContext;

/// Most mesh-wall triangles sent to a viewer; a larger wall mesh is left
/// out of the view rather than stalling every connect.
pub const MAX_VIEW_TRIANGLES: usize = 200_000;

/// A particle type as the page draws it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewType {
    pub name: String,
    /// Sphere radius, or a polyhedron's bounding radius (m).
    pub radius: f64,
    /// 0: sphere; k + 1: `shapes[k]`.
    pub shape: u32,
}

/// A convex polyhedron in its body frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewShape {
    /// Vertices (m), three numbers each.
    pub vertices: Vec<f32>,
    /// Each face's vertex indices, counter-clockwise seen from outside.
    pub faces: Vec<Vec<u32>>,
}

/// A triangle-mesh wall.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewMesh {
    pub name: String,
    pub gate: bool,
    /// Triangles, nine numbers each (m).
    pub triangles: Vec<f32>,
}

/// The scene description sent at connect (the `hello` message).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ViewScene {
    pub name: String,
    pub domain: ([f64; 3], [f64; 3]),
    pub types: Vec<ViewType>,
    pub shapes: Vec<ViewShape>,
    pub meshes: Vec<ViewMesh>,
    pub gravity: [f64; 3],
    pub n_particles: usize,
}

impl ViewScene {
    /// The view of a checked model.
    pub fn from_model(model: &Model) -> Self {
        let types = model
            .types
            .iter()
            .map(|t| ViewType {
                name: t.name.clone(),
                radius: t.radius,
                shape: t.shape,
            })
            .collect();
        let shapes = model
            .shapes
            .iter()
            .map(|h| ViewShape {
                vertices: h.vertices.iter().flatten().map(|&c| c as f32).collect(),
                faces: h
                    .faces
                    .iter()
                    .map(|f| f.vertices.iter().map(|&v| v as u32).collect())
                    .collect(),
            })
            .collect();
        ViewScene {
            name: model.name.clone(),
            domain: model.domain,
            types,
            shapes,
            meshes: view_meshes(model),
            gravity: model.gravity,
            n_particles: model.n_particles(),
        }
    }

    /// What steering commands may name.
    pub fn command_context(&self) -> CommandContext {
        CommandContext {
            gates: self
                .meshes
                .iter()
                .filter(|m| m.gate)
                .map(|m| m.name.clone())
                .collect(),
        }
    }

    /// The `hello` message, JSON.
    pub fn hello(&self) -> String {
        serde_json::json!({"type": "hello", "version": crate::view::frame::VERSION, "scene": self})
            .to_string()
    }
}

fn view_meshes(model: &Model) -> Vec<ViewMesh> {
    let mut budget = MAX_VIEW_TRIANGLES;
    let mut out = Vec::new();
    for m in &model.meshes {
        let gate = m.opens_at.is_some();
        // A gate is always kept: the view must show what steering opens.
        if m.triangles.len() > budget && !gate {
            continue;
        }
        budget = budget.saturating_sub(m.triangles.len());
        out.push(ViewMesh {
            name: m.name.clone(),
            gate,
            triangles: m
                .triangles
                .iter()
                .flatten()
                .flatten()
                .map(|&c| c as f32)
                .collect(),
        });
    }
    out
}
