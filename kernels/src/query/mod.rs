//! Narrow phase: one `contact_[shape1]_[shape2]` function per shape pair, each
//! in its own file. Each returns the contact geometry with the normal from
//! body 1 to body 2, or `None` when the bodies do not touch.

mod contact_polyhedron_plane;
mod contact_polyhedron_polyhedron;
mod contact_polyhedron_triangle;
mod contact_sphere_plane;
mod contact_sphere_polyhedron;
mod contact_sphere_sphere;
mod contact_sphere_triangle;
mod patch;

pub use contact_polyhedron_plane::contact_polyhedron_plane;
pub use contact_polyhedron_polyhedron::{
    contact_polyhedron_polyhedron, contact_polyhedron_polyhedron_flagged, Pose, NEAR_PARALLEL_SIN,
};
pub use contact_polyhedron_triangle::contact_polyhedron_triangle;
pub use contact_sphere_plane::contact_sphere_plane;
pub use contact_sphere_polyhedron::contact_sphere_polyhedron;
pub use contact_sphere_sphere::contact_sphere_sphere;
pub use contact_sphere_triangle::{
    closest_point_triangle, contact_sphere_triangle, owns_feature, TriangleFeature,
};
pub use patch::pressure_centre;
