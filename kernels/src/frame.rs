//! The live view's frame of each particle, quantized: its position over
//! the domain box, its orientation, its type and its speed, in the
//! layout of `host/src/view/frame.rs` (positions `3n × u16`, orientations
//! `4n × i8`, types `n × u16`, speeds `n × u16`, each array in id order).
//! The host's encoder and the GPU's `blaze_frame` quantize with these
//! functions, so a frame read back from the device is the one the host
//! would have encoded from the same state, up to the f32 sum of a
//! compensated position.

use crate::forces::StateView;
use crate::math::{Rotation, Scalar, Vector3, Q, V3};

/// Steps of a quantized position axis or speed.
pub const STEPS_U16: f64 = 65535.0;
/// The type a removed particle (bit 31 of its type) or a type past `u16`
/// is sent with; the page does not draw it.
pub const HIDDEN_TYPE: u16 = u16::MAX;
/// Bytes per particle: 3 positions, 4 orientation bytes, a type, a speed.
pub const PARTICLE_BYTES: usize = 14;

/// `x` rounded to the nearest whole number, halves away from zero, as an
/// `i32` (saturating; NaN gives 0).
#[inline(always)]
fn round_i32<R: Scalar>(x: R) -> i32 {
    if x < R::ZERO {
        -(R::HALF - x).floor_i32()
    } else {
        (x + R::HALF).floor_i32()
    }
}

/// `x` over `[lo, hi]` in 65535 steps (0 for an empty span or NaN).
#[inline(always)]
pub fn quantize_axis<R: Scalar>(x: R, lo: R, hi: R) -> u16 {
    let span = hi - lo;
    if !(span > R::ZERO) {
        return 0;
    }
    round_i32((x - lo) / span * R::lit(STEPS_U16)).clamp(0, u16::MAX as i32) as u16
}

/// `round(127 q)` of the unit quaternion along `q` (w, x, y, z), with
/// `w >= 0` (q and -q are one rotation); the identity for a zero or NaN
/// `q`.
#[inline(always)]
pub fn quantize_quat<R: Scalar>(q: [R; 4]) -> [i8; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if !(n > R::ZERO) {
        return [127, 0, 0, 0];
    }
    let scale = if q[0] < R::ZERO {
        -R::lit(127.0)
    } else {
        R::lit(127.0)
    } / n;
    q.map(|c| round_i32(c * scale).clamp(-127, 127) as i8)
}

/// The type a particle is sent with.
#[inline(always)]
pub fn frame_type(ptype: u32) -> u16 {
    if ptype < HIDDEN_TYPE as u32 {
        ptype as u16
    } else {
        HIDDEN_TYPE
    }
}

/// One particle of a frame, quantized.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameEntry {
    pub pos: [u16; 3],
    pub quat: [i8; 4],
    pub ptype: u16,
    pub speed: u16,
}

/// A particle at `pos` turned by `quat`, moving at `speed`, in the
/// domain `lo`..`hi`, its speed over `[0, max_speed]`.
#[inline(always)]
pub fn frame_entry<R: Scalar>(
    pos: V3<R>,
    quat: Q<R>,
    speed: R,
    ptype: u32,
    (lo, hi): (V3<R>, V3<R>),
    max_speed: R,
) -> FrameEntry {
    let xyz = |v: V3<R>| [v.x(), v.y(), v.z()];
    let (p, l, h) = (xyz(pos), xyz(lo), xyz(hi));
    FrameEntry {
        pos: [0, 1, 2].map(|a| quantize_axis(p[a], l[a], h[a])),
        quat: quantize_quat(quat.wxyz()),
        ptype: frame_type(ptype),
        speed: quantize_axis(speed, R::ZERO, max_speed),
    }
}

/// Slot `i` of a state of `n` particles (its compensated position
/// `pos + carry`) as its bytes in the frame's arrays, each with its
/// offset; `None` where the slot is past the state or its id past `n`.
#[inline(always)]
pub fn slot_bytes<R: Scalar>(
    i: usize,
    s: &StateView<'_, R>,
    carry: &[V3<R>],
    bounds: (V3<R>, V3<R>),
    max_speed: R,
) -> Option<[(usize, u8); PARTICLE_BYTES]> {
    let n = s.pos.len();
    let id = *s.id.get(i)? as usize;
    if id >= n {
        return None;
    }
    let e = frame_entry(
        *s.pos.get(i)? + *carry.get(i)?,
        *s.quat.get(i)?,
        s.vel.get(i)?.length(),
        *s.ptype.get(i)?,
        bounds,
        max_speed,
    );
    Some(e.bytes_at(id, n))
}

impl FrameEntry {
    /// Each byte of the entry with its offset in the particle arrays of a
    /// frame of `n` particles, where the entry is particle `id`'s.
    #[inline(always)]
    pub fn bytes_at(&self, id: usize, n: usize) -> [(usize, u8); PARTICLE_BYTES] {
        let [x, y, z] = self.pos.map(u16::to_le_bytes);
        let [q0, q1, q2, q3] = self.quat.map(|c| c as u8);
        let [t0, t1] = self.ptype.to_le_bytes();
        let [s0, s1] = self.speed.to_le_bytes();
        let (p, q, t, s) = (6 * id, 6 * n + 4 * id, 10 * n + 2 * id, 12 * n + 2 * id);
        [
            (p, x[0]),
            (p + 1, x[1]),
            (p + 2, y[0]),
            (p + 3, y[1]),
            (p + 4, z[0]),
            (p + 5, z[1]),
            (q, q0),
            (q + 1, q1),
            (q + 2, q2),
            (q + 3, q3),
            (t, t0),
            (t + 1, t1),
            (s, s0),
            (s + 1, s1),
        ]
    }
}

/// Writes an entry's bytes ([`FrameEntry::bytes_at`], [`slot_bytes`]) into
/// a frame's arrays `out` on the host; offsets past `out` are left out.
pub fn write_bytes(out: &mut [u8], bytes: [(usize, u8); PARTICLE_BYTES]) {
    for (at, b) in bytes {
        if let Some(o) = out.get_mut(at) {
            *o = b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_round_to_the_nearest_step_and_clamp() {
        assert_eq!(quantize_axis(0.0f64, 0.0, 1.0), 0);
        assert_eq!(quantize_axis(1.0f64, 0.0, 1.0), 65535);
        assert_eq!(quantize_axis(0.5f64, 0.0, 1.0), 32768);
        assert_eq!(quantize_axis(-3.0f64, 0.0, 1.0), 0);
        assert_eq!(quantize_axis(7.0f32, 0.0, 1.0), 65535);
        assert_eq!(quantize_axis(f64::NAN, 0.0, 1.0), 0);
        assert_eq!(quantize_axis(0.3f64, 1.0, 1.0), 0);
    }

    #[test]
    fn orientations_keep_w_non_negative() {
        assert_eq!(quantize_quat([1.0f64, 0.0, 0.0, 0.0]), [127, 0, 0, 0]);
        assert_eq!(quantize_quat([-1.0f64, 0.0, 0.0, 0.0]), [127, 0, 0, 0]);
        let h = 0.5f64.sqrt();
        assert_eq!(quantize_quat([-h, 0.0, -h, 0.0]), [90, 0, 90, 0]);
        assert_eq!(quantize_quat([0.0f64, 0.0, 0.0, 0.0]), [127, 0, 0, 0]);
    }

    #[test]
    fn removed_and_wide_types_are_hidden() {
        assert_eq!(frame_type(3), 3);
        assert_eq!(frame_type(1 << 31 | 3), HIDDEN_TYPE);
        assert_eq!(frame_type(70_000), HIDDEN_TYPE);
    }
}
