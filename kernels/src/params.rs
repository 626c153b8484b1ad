//! The read-only tables a step reads: particle types, contact parameters,
//! walls, the grid and the step constants. `#[repr(C)]` and `Pod` in f32 so
//! the CUDA backend can upload them as they are (the paper keeps them in
//! constant memory).

use crate::math::{Scalar, TypeId, Vector3, V3};

/// Shape codes of [`ParticleType::shape`].
pub const SHAPE_SPHERE: u32 = 0;

/// One particle type: geometry and mass properties in the body frame, whose
/// axes are the principal axes and whose origin is the centre of mass.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleType<R: Scalar> {
    /// Sphere radius, or the bounding radius of a non-spherical shape.
    pub radius: R,
    pub mass: R,
    pub inv_mass: R,
    /// Principal moments of inertia (kg m^2).
    pub inertia: V3<R>,
    pub inv_inertia: V3<R>,
    pub shape: u32,
    pub material: u32,
}

/// Spring-dashpot parameters of one contact pair (type-type or wall-type).
/// Damping is already resolved for the pair's effective mass. `kt = 0`:
/// the history-free tangential law of eq. 3; `kt > 0` (in a scene with a
/// contact store): a tangential spring with history. `y_eff > 0`: the
/// Hertz-Mindlin law (with history), whose stiffnesses and dampings follow
/// the overlap (`contact_model::hertz_mindlin`) in place of `kn`, `eta`,
/// `kt` and `gamma`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ContactParams<R: Scalar> {
    /// Normal spring stiffness K_N (N/m).
    pub kn: R,
    /// Normal viscous damping eta (N s/m), acting on the normal relative velocity.
    pub eta: R,
    /// Coulomb friction coefficient mu.
    pub mu: R,
    /// Tangential viscous coefficient gamma (N s/m): of eq. 3, or the
    /// tangential spring's dashpot.
    pub gamma: R,
    /// Tangential spring stiffness k_t (N/m); 0 for the history-free law.
    pub kt: R,
    /// Rolling friction coefficient mu_r of the `cdt` torque; 0 for none.
    pub roll_mu: R,
    /// Effective radius R* of the pair (m): the rolling radius, and
    /// Hertz's.
    pub r_roll: R,
    /// Hertz-Mindlin: effective Young's and shear moduli (Pa; 0 for the
    /// linear law), effective mass (kg) and damping ratio.
    pub y_eff: R,
    pub g_eff: R,
    pub m_eff: R,
    pub zeta: R,
    /// The rolling model with `roll_mu > 0`: [`ROLL_CDT`] or [`ROLL_EPSD2`].
    pub rolling: u32,
}

/// LIGGGHTS' `rolling_model cdt`: a constant torque against the relative spin.
pub const ROLL_CDT: u32 = 0;
/// LIGGGHTS' `rolling_model epsd2`: an elastic-plastic rolling spring.
pub const ROLL_EPSD2: u32 = 1;

/// An infinite plane wall. Particles live on the side `normal` points to.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane<R: Scalar> {
    pub point: V3<R>,
    /// Unit normal, pointing into the region particles occupy.
    pub normal: V3<R>,
}

/// One triangle of a mesh wall, two-sided. `flags`: bit 0 enabled (a gate
/// clears it when it opens); bits 1-3 this triangle owns edge ab, bc, ca;
/// bits 4-6 it owns vertex a, b, c; bits 7-15 how each edge meets its
/// neighbour (`TRI_EDGE_*`). A feature shared by several triangles is owned
/// by one, so a sphere touching a shared edge or vertex feels one contact,
/// not one per triangle.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle<R: Scalar> {
    pub a: V3<R>,
    pub b: V3<R>,
    pub c: V3<R>,
    /// Unit normal, (b - a) x (c - a) normalised.
    pub normal: V3<R>,
    /// Row of the wall-parameter table (the mesh's wall index).
    pub wall: u32,
    pub flags: u32,
}

pub const TRI_ENABLED: u32 = 1;
pub const TRI_OWNS_EDGE0: u32 = 1 << 1;
pub const TRI_OWNS_VERTEX0: u32 = 1 << 4;
/// Edge k's neighbour in the mesh rises to the normal's side of this
/// triangle (bit `TRI_EDGE_ABOVE0 << k`), falls to the other side, or
/// continues its plane; an edge with none of the three bits is a boundary.
/// The crease is concave seen from the side the neighbour rises to.
pub const TRI_EDGE_ABOVE0: u32 = 1 << 7;
pub const TRI_EDGE_BELOW0: u32 = 1 << 10;
pub const TRI_EDGE_FLAT0: u32 = 1 << 13;

/// Uniform grid over the domain. Positions outside it are clamped into the
/// border cells: clamping is 1-Lipschitz in cell coordinates, so neighbours
/// stay neighbours and no contact is lost, only time.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridParams<R: Scalar> {
    pub origin: V3<R>,
    pub cell_size: R,
    pub inv_cell_size: R,
    pub dims: [u32; 3],
    pub _pad: u32,
}

/// Step constants.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepParams<R: Scalar> {
    pub dt: R,
    pub gravity: V3<R>,
    /// Quadratic drag coefficient alpha of F = -alpha |v| v (kg/m).
    pub drag: R,
    pub n_particles: u32,
    pub n_types: u32,
    pub n_walls: u32,
    pub _pad: u32,
}

impl<R: Scalar> ParticleType<R> {
    /// A solid sphere of the given radius and density.
    pub fn sphere(radius: R, density: R, material: u32) -> Self {
        let volume = R::lit(4.0 / 3.0 * core::f64::consts::PI) * radius * radius * radius;
        let mass = density * volume;
        let i = R::lit(0.4) * mass * radius * radius;
        ParticleType {
            radius,
            mass,
            inv_mass: R::ONE / mass,
            inertia: V3::<R>::splat(i),
            inv_inertia: V3::<R>::splat(R::ONE / i),
            shape: SHAPE_SPHERE,
            material,
        }
    }
}

/// Index of the type-type entry in the pair table (row-major, symmetric).
#[inline(always)]
pub fn pair_index(t1: TypeId, t2: TypeId, n_types: u32) -> usize {
    (t1 as usize) * (n_types as usize) + t2 as usize
}

/// Index of the wall-type entry in the wall table.
#[inline(always)]
pub fn wall_index(wall: usize, t: TypeId, n_types: u32) -> usize {
    wall * (n_types as usize) + t as usize
}

macro_rules! pod_f32 {
    ($($t:ident),*) => {$(
        // SAFETY: every field is a 4-byte f32, glam Vec3 (3 x f32, align 4) or
        // u32 under repr(C): no padding, and any bit pattern is valid.
        unsafe impl bytemuck::Zeroable for $t<f32> {}
        unsafe impl bytemuck::Pod for $t<f32> {}
    )*};
}
pod_f32!(
    ParticleType,
    ContactParams,
    Plane,
    Triangle,
    GridParams,
    StepParams
);

const _: () = {
    assert!(core::mem::size_of::<ParticleType<f32>>() == 44);
    assert!(core::mem::size_of::<ContactParams<f32>>() == 48);
    assert!(core::mem::size_of::<Plane<f32>>() == 24);
    assert!(core::mem::size_of::<Triangle<f32>>() == 56);
    assert!(core::mem::size_of::<GridParams<f32>>() == 36);
    assert!(core::mem::size_of::<StepParams<f32>>() == 36);
};
