//! Scalar, vector and rotation types the kernels are written over, and the
//! named index types.
//!
//! Every formula is generic over [`Scalar`], so the same source runs in `f32`
//! (the production precision, [`Real`], and the only one the GPU builds) and
//! in `f64` (the CPU reference). The vector and quaternion types are glam's;
//! the traits below expose just the operations the physics uses, so that
//! generic code reads like plain glam code.
//!
//! Square roots and trigonometry go through [`Scalar`] rather than glam's
//! `length()`/`normalize()`: on the host they are std's hardware versions, on
//! nvptx64 the LLVM intrinsics, never a software libm loop.

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// The production precision: what the GPU runs and what the CPU runs unless
/// the f64 reference is asked for.
pub type Real = f32;

/// Index of a particle in the state arrays. 32 bits: up to 4.29e9 particles,
/// far beyond one GPU's memory.
pub type ParticleId = u32;

/// Linear cell index of the broad-phase grid, `x + nx*(y + ny*z)`. 32 bits;
/// the host caps the cell count below `u32::MAX`.
pub type CellKey = u32;

/// Index into the particle-type table. 32 bits for alignment; tables hold a
/// handful of entries.
pub type TypeId = u32;

/// Marks an empty cell in the cell-start table.
pub const EMPTY_CELL: u32 = u32::MAX;

/// A floating-point type the kernels can be instantiated for.
pub trait Scalar:
    Copy
    + Default
    + Debug
    + PartialEq
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Send
    + Sync
    + bytemuck::Pod
    + 'static
{
    type Vec3: Vector3<Self>;
    type Quat: Rotation<Self>;
    const ZERO: Self;
    const ONE: Self;
    const HALF: Self;
    const TWO: Self;
    const MAX: Self;
    /// Name used in CLI flags and file headers.
    const NAME: &'static str;

    /// Converts a literal or a host-side parameter.
    fn lit(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn from_u32(x: u32) -> Self;
    fn sqrt(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn abs(self) -> Self;
    fn is_finite(self) -> bool;
    /// Rounds towards negative infinity and converts, saturating; NaN gives 0.
    fn floor_i32(self) -> i32;

    #[inline(always)]
    fn min(self, other: Self) -> Self {
        if other < self {
            other
        } else {
            self
        }
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        if other > self {
            other
        } else {
            self
        }
    }
}

/// The 3-vector operations the physics uses.
pub trait Vector3<R>:
    Copy
    + Default
    + Debug
    + PartialEq
    + Add<Output = Self>
    + Sub<Output = Self>
    + Neg<Output = Self>
    + Mul<R, Output = Self>
    + Div<R, Output = Self>
    + Mul<Self, Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign<R>
    + Send
    + Sync
    + bytemuck::Pod
    + 'static
{
    const ZERO: Self;
    fn new(x: R, y: R, z: R) -> Self;
    fn splat(v: R) -> Self;
    fn x(self) -> R;
    fn y(self) -> R;
    fn z(self) -> R;
    fn dot(self, rhs: Self) -> R;
    fn cross(self, rhs: Self) -> Self;
    fn length_squared(self) -> R;
    fn length(self) -> R;
    fn is_finite(self) -> bool;
}

/// Unit quaternions as rotations. Component order follows the output files:
/// (w, x, y, z).
pub trait Rotation<R: Scalar>:
    Copy + Debug + PartialEq + Send + Sync + bytemuck::Pod + 'static
{
    const IDENTITY: Self;
    fn from_wxyz(w: R, x: R, y: R, z: R) -> Self;
    fn wxyz(self) -> [R; 4];
    /// `self * rhs` (apply `rhs` first).
    fn compose(self, rhs: Self) -> Self;
    /// The inverse rotation.
    fn conjugate(self) -> Self;
    /// Body frame to world frame.
    fn rotate(self, v: R::Vec3) -> R::Vec3;
    /// World frame to body frame.
    fn inverse_rotate(self, v: R::Vec3) -> R::Vec3;
    fn is_finite(self) -> bool;
}

macro_rules! impl_scalar {
    ($r:ty, $v:ty, $q:ty, $name:literal, $sqrt:path, $sin:path, $cos:path, $floor:path) => {
        impl Scalar for $r {
            type Vec3 = $v;
            type Quat = $q;
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const HALF: Self = 0.5;
            const TWO: Self = 2.0;
            const MAX: Self = <$r>::MAX;
            const NAME: &'static str = $name;
            #[inline(always)]
            fn lit(x: f64) -> Self {
                x as $r
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn from_u32(x: u32) -> Self {
                x as $r
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $sqrt(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                $sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                $cos(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                if self < 0.0 {
                    -self
                } else {
                    self
                }
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$r>::is_finite(self)
            }
            #[inline(always)]
            fn floor_i32(self) -> i32 {
                $floor(self) as i32
            }
        }

        impl Vector3<$r> for $v {
            const ZERO: Self = <$v>::ZERO;
            #[inline(always)]
            fn new(x: $r, y: $r, z: $r) -> Self {
                <$v>::new(x, y, z)
            }
            #[inline(always)]
            fn splat(v: $r) -> Self {
                <$v>::splat(v)
            }
            #[inline(always)]
            fn x(self) -> $r {
                self.x
            }
            #[inline(always)]
            fn y(self) -> $r {
                self.y
            }
            #[inline(always)]
            fn z(self) -> $r {
                self.z
            }
            #[inline(always)]
            fn dot(self, rhs: Self) -> $r {
                self.x * rhs.x + self.y * rhs.y + self.z * rhs.z
            }
            #[inline(always)]
            fn cross(self, rhs: Self) -> Self {
                <$v>::cross(self, rhs)
            }
            #[inline(always)]
            fn length_squared(self) -> $r {
                Vector3::dot(self, self)
            }
            #[inline(always)]
            fn length(self) -> $r {
                $sqrt(Vector3::dot(self, self))
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
            }
        }

        impl Rotation<$r> for $q {
            const IDENTITY: Self = <$q>::IDENTITY;
            #[inline(always)]
            fn from_wxyz(w: $r, x: $r, y: $r, z: $r) -> Self {
                <$q>::from_xyzw(x, y, z, w)
            }
            #[inline(always)]
            fn wxyz(self) -> [$r; 4] {
                [self.w, self.x, self.y, self.z]
            }
            #[inline(always)]
            fn compose(self, rhs: Self) -> Self {
                self * rhs
            }
            #[inline(always)]
            fn conjugate(self) -> Self {
                <$q>::from_xyzw(-self.x, -self.y, -self.z, self.w)
            }
            #[inline(always)]
            fn rotate(self, v: $v) -> $v {
                // v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z)
                let u = <$v>::new(self.x, self.y, self.z);
                let t = Vector3::cross(u, v) * 2.0;
                v + t * self.w + Vector3::cross(u, t)
            }
            #[inline(always)]
            fn inverse_rotate(self, v: $v) -> $v {
                let u = <$v>::new(-self.x, -self.y, -self.z);
                let t = Vector3::cross(u, v) * 2.0;
                v + t * self.w + Vector3::cross(u, t)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                self.x.is_finite() && self.y.is_finite() && self.z.is_finite() && self.w.is_finite()
            }
        }
    };
}

#[cfg(feature = "std")]
mod fns {
    extern crate std;
    #[inline(always)]
    pub fn sqrt32(x: f32) -> f32 {
        x.sqrt()
    }
    #[inline(always)]
    pub fn sin32(x: f32) -> f32 {
        x.sin()
    }
    #[inline(always)]
    pub fn cos32(x: f32) -> f32 {
        x.cos()
    }
    #[inline(always)]
    pub fn floor32(x: f32) -> f32 {
        x.floor()
    }
    #[inline(always)]
    pub fn sqrt64(x: f64) -> f64 {
        x.sqrt()
    }
    #[inline(always)]
    pub fn sin64(x: f64) -> f64 {
        x.sin()
    }
    #[inline(always)]
    pub fn cos64(x: f64) -> f64 {
        x.cos()
    }
    #[inline(always)]
    pub fn floor64(x: f64) -> f64 {
        x.floor()
    }
}

#[cfg(all(not(feature = "std"), target_arch = "nvptx64"))]
mod fns {
    // sqrt and floor: LLVM intrinsics, lowered to PTX sqrt.rn and cvt.rmi.
    use core::intrinsics;
    #[inline(always)]
    pub fn sqrt32(x: f32) -> f32 {
        intrinsics::sqrtf32(x)
    }
    // The NVPTX backend cannot select llvm.sin/llvm.cos without fast-math,
    // so these go through glam's libm (a polynomial, no loops).
    #[inline(always)]
    pub fn sin32(x: f32) -> f32 {
        glam::Vec2::from_angle(x).y
    }
    #[inline(always)]
    pub fn cos32(x: f32) -> f32 {
        glam::Vec2::from_angle(x).x
    }
    #[inline(always)]
    pub fn floor32(x: f32) -> f32 {
        intrinsics::floorf32(x)
    }
    #[inline(always)]
    pub fn sqrt64(x: f64) -> f64 {
        intrinsics::sqrtf64(x)
    }
    #[inline(always)]
    pub fn sin64(x: f64) -> f64 {
        glam::DVec2::from_angle(x).y
    }
    #[inline(always)]
    pub fn cos64(x: f64) -> f64 {
        glam::DVec2::from_angle(x).x
    }
    #[inline(always)]
    pub fn floor64(x: f64) -> f64 {
        intrinsics::floorf64(x)
    }
}

#[cfg(all(not(feature = "std"), not(target_arch = "nvptx64")))]
compile_error!(
    "blaze-kernels needs the `std` feature on the host; only nvptx64 builds go without it"
);

impl_scalar!(
    f32,
    glam::Vec3,
    glam::Quat,
    "f32",
    fns::sqrt32,
    fns::sin32,
    fns::cos32,
    fns::floor32
);
impl_scalar!(
    f64,
    glam::DVec3,
    glam::DQuat,
    "f64",
    fns::sqrt64,
    fns::sin64,
    fns::cos64,
    fns::floor64
);

/// Shorthand for a scalar type's vector.
pub type V3<R> = <R as Scalar>::Vec3;
/// Shorthand for a scalar type's quaternion.
pub type Q<R> = <R as Scalar>::Quat;

/// A vector of precision `R` from f64 components (rounded to nearest).
#[inline(always)]
pub fn v3<R: Scalar>(a: [f64; 3]) -> V3<R> {
    V3::<R>::new(R::lit(a[0]), R::lit(a[1]), R::lit(a[2]))
}

/// A vector's components in f64 (exact).
#[inline(always)]
pub fn to_f64x3<R: Scalar>(v: V3<R>) -> [f64; 3] {
    [v.x().to_f64(), v.y().to_f64(), v.z().to_f64()]
}
