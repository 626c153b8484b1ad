//! What a viewer is told once, at connect: the particle types, their
//! shapes as vertex and face lists, the mesh walls and gates, the plane
//! and box walls as polygons, the domain.
//! The page builds its instanced meshes from it; frames then carry only
//! what moves.

use glam::DVec3;
use serde::Serialize;

use crate::engine::model::{Model, WallPlane};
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

/// A plane wall, or one face of a box wall, as the convex polygon the
/// page draws: the plane clipped to the domain and, for a box, to its
/// other faces' inner sides.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewPlane {
    pub name: String,
    /// The side particles are on (unit).
    pub normal: [f32; 3],
    /// Corners in order around the polygon, three numbers each (m); fewer
    /// than three corners: the wall misses the domain and is not sent.
    pub polygon: Vec<f32>,
}

/// The scene description sent at connect (the `hello` message).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ViewScene {
    pub name: String,
    pub domain: ([f64; 3], [f64; 3]),
    pub types: Vec<ViewType>,
    pub shapes: Vec<ViewShape>,
    pub meshes: Vec<ViewMesh>,
    pub planes: Vec<ViewPlane>,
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
            planes: view_planes(&model.walls, model.domain),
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
            n_particles: self.n_particles,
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

/// Each plane clipped to the domain and, for the faces of one box (the
/// planes of one `[[wall]]` entry), to its siblings' inner sides, so that
/// a box is drawn as its own faces, not as planes across the domain.
pub fn view_planes(walls: &[WallPlane], domain: ([f64; 3], [f64; 3])) -> Vec<ViewPlane> {
    walls
        .iter()
        .filter_map(|w| {
            let siblings = walls
                .iter()
                .filter(|o| o.wall_index == w.wall_index && !std::ptr::eq(*o, w));
            let mut poly = plane_in_box(w, domain);
            for o in siblings {
                poly = clip(
                    &poly,
                    DVec3::from_array(o.normal),
                    DVec3::from_array(o.point),
                );
            }
            (poly.len() >= 3).then(|| ViewPlane {
                name: w.name.clone(),
                normal: w.normal.map(|c| c as f32),
                polygon: poly
                    .iter()
                    .flat_map(|p| p.to_array())
                    .map(|c| c as f32)
                    .collect(),
            })
        })
        .collect()
}

/// The plane's part inside the domain box: a square on the plane larger
/// than the box, clipped by the box's six faces.
fn plane_in_box(w: &WallPlane, (lo, hi): ([f64; 3], [f64; 3])) -> Vec<DVec3> {
    let (lo, hi) = (DVec3::from_array(lo), DVec3::from_array(hi));
    let n = DVec3::from_array(w.normal).normalize_or_zero();
    if n == DVec3::ZERO {
        return Vec::new();
    }
    let point = DVec3::from_array(w.point);
    let centre = 0.5 * (lo + hi);
    let on_plane = centre - n * n.dot(centre - point);
    let size = (hi - lo).length().max(1e-9);
    let (u, v) = n.any_orthonormal_pair();
    let mut poly: Vec<DVec3> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(a, b)| on_plane + size * (a * u + b * v))
        .collect();
    for a in 0..3 {
        let e = DVec3::AXES[a];
        poly = clip(&poly, e, lo);
        poly = clip(&poly, -e, hi);
    }
    poly
}

/// Sutherland-Hodgman: the part of a convex polygon where
/// `normal . (x - point) >= 0`.
fn clip(poly: &[DVec3], normal: DVec3, point: DVec3) -> Vec<DVec3> {
    let side = |x: DVec3| normal.dot(x - point);
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (sa, sb) = (side(a), side(b));
        if sa >= 0.0 {
            out.push(a);
        }
        if (sa >= 0.0) != (sb >= 0.0) {
            out.push(a + (b - a) * (sa / (sa - sb)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(name: &str, point: [f64; 3], normal: [f64; 3], wall_index: usize) -> WallPlane {
        WallPlane {
            name: name.into(),
            point,
            normal,
            material: 0,
            wall_index,
        }
    }

    fn corners(p: &ViewPlane) -> Vec<[f32; 3]> {
        p.polygon.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
    }

    #[test]
    fn a_floor_spans_the_domain() {
        let domain = ([0.0, 0.0, 0.0], [0.2, 0.1, 0.4]);
        let v = view_planes(
            &[wall("floor", [0.0, 0.0, 0.05], [0.0, 0.0, 1.0], 0)],
            domain,
        );
        assert_eq!(v.len(), 1);
        let c = corners(&v[0]);
        assert_eq!(c.len(), 4, "{c:?}");
        for p in &c {
            assert!((p[2] - 0.05).abs() < 1e-6, "{c:?}");
            let at_x = p[0].abs() < 1e-6 || (p[0] - 0.2).abs() < 1e-6;
            let at_y = p[1].abs() < 1e-6 || (p[1] - 0.1).abs() < 1e-6;
            assert!(at_x && at_y, "not a domain corner: {p:?}");
        }
    }

    #[test]
    fn a_box_is_its_faces_and_a_plane_outside_is_left_out() {
        let domain = ([0.0; 3], [1.0; 3]);
        let (lo, hi) = ([0.2, 0.2, 0.2], [0.6, 0.5, 0.4]);
        let mut walls = vec![wall("out", [0.0, 0.0, 2.0], [0.0, 0.0, 1.0], 0)];
        for a in 0..3 {
            let mut inward = [0.0; 3];
            inward[a] = 1.0;
            walls.push(wall("bin", lo, inward, 1));
            walls.push(wall("bin", hi, inward.map(|c| -c), 1));
        }
        let v = view_planes(&walls, domain);
        assert_eq!(v.len(), 6, "the plane above the domain is not drawn");
        for face in &v {
            let c = corners(face);
            assert_eq!(c.len(), 4);
            for p in &c {
                for a in 0..3 {
                    assert!(
                        p[a] >= lo[a] as f32 - 1e-6 && p[a] <= hi[a] as f32 + 1e-6,
                        "{p:?} outside the box"
                    );
                }
            }
        }
    }
}
