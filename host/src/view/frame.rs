//! The frame a viewer draws and its compact binary encoding.
//!
//! A [`Frame`] is one moment of a run: the step, the time, the rate, the
//! kinetic energy, the discharge readings when the scene has a discharge
//! plane, and every particle's position, orientation, type and speed. The
//! page decodes the encoding in `assets/view.js` (`decodeFrame`);
//! [`decode`] here mirrors it so the tests can check the two ends agree.
//!
//! Layout, little-endian (the page reads the arrays as typed arrays, so
//! every `u16` array starts at an even offset):
//!
//! | offset | field |
//! | --- | --- |
//! | 0 | magic `BLZ1` |
//! | 4 | version `u16`, flags `u16` (bit 0: discharge readings, bit 1: paused) |
//! | 8 | step `u64` |
//! | 16 | time, particle-steps/s, kinetic energy, discharged mass, flow rate: `f64` each |
//! | 56 | domain min, domain max, gravity: `3 × f32` each |
//! | 92 | largest speed `f32`, particle count `u32` |
//! | 100 | stride `u32`: the frame carries the particles of id 0, k, 2k, … |
//! | 104 | positions `3n × u16`, orientations `4n × i8`, types `n × u16`, speeds `n × u16` |
//!
//! A full frame has stride 1 (particle `i` is id `i`: rows come sorted by
//! id); a decimated one ([`Frame::encode_decimated`], for a viewer whose
//! link is behind) carries every k-th particle, so that it fits a budget.
//!
//! A position is quantized over the domain box (65535 steps per axis), an
//! orientation as `round(127 q)` with `w >= 0` (q and -q are the same
//! rotation), a speed over `[0, largest speed]`. A type of [`HIDDEN_TYPE`]
//! marks a removed particle, which the page does not draw.

use blaze_kernels::frame::{frame_entry, frame_type, write_bytes, STEPS_U16};
pub use blaze_kernels::frame::{HIDDEN_TYPE, PARTICLE_BYTES};
use glam::{DQuat, DVec3};

use crate::backend::ParticleRow;
use crate::view::pool::FrameBytes;

/// The first four bytes of an encoded frame.
pub const MAGIC: [u8; 4] = *b"BLZ1";
/// The layout version the page understands.
pub const VERSION: u16 = 2;
/// Bytes before the particle arrays.
pub const HEADER_BYTES: usize = 104;

const FLAG_DISCHARGE: u16 = 1;
const FLAG_PAUSED: u16 = 2;

/// Mass out of the bed and its rate, in a scene with a discharge plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DischargeReading {
    /// Discharged mass (kg).
    pub mass: f64,
    /// Flow rate (kg/s).
    pub flow_rate: f64,
}

/// One particle as the view needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameParticle {
    pub pos: [f64; 3],
    /// (w, x, y, z), unit.
    pub quat: [f64; 4],
    /// The model's type index, or [`HIDDEN_TYPE`] for a removed particle.
    pub ptype: u16,
    /// |v| (m/s).
    pub speed: f32,
}

impl FrameParticle {
    /// A backend's row; a removed particle (bit 31 of its type, see
    /// ARCHITECTURE.md) or a type past `u16` becomes hidden.
    pub fn from_row(r: &ParticleRow) -> Self {
        let [vx, vy, vz] = r.vel;
        FrameParticle {
            pos: r.pos,
            quat: r.quat,
            ptype: frame_type(r.ptype),
            speed: (vx * vx + vy * vy + vz * vz).sqrt() as f32,
        }
    }
}

/// One moment of a run, as published to viewers.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Particle-steps per second of wall time, over the last interval.
    pub rate: f64,
    /// Kinetic energy (J).
    pub kinetic_energy: f64,
    pub discharge: Option<DischargeReading>,
    /// The gravity the run uses now (m/s²), which steering may tilt.
    pub gravity: [f64; 3],
    pub paused: bool,
    /// The box positions are quantized over (the model's domain).
    pub domain: ([f64; 3], [f64; 3]),
    /// The particles, in id order; empty where `packed` holds them.
    pub particles: Vec<FrameParticle>,
    /// The particles already quantized (by the GPU), in place of
    /// `particles`.
    pub packed: Option<PackedParticles>,
}

/// A frame's particle arrays as the encoding lays them out (positions,
/// orientations, types, speeds; each in id order), quantized by
/// [`blaze_kernels::frame`] where the state lives.
#[derive(Clone, Debug, PartialEq)]
pub struct PackedParticles {
    pub n: usize,
    /// The speed the largest quantized speed stands for.
    pub max_speed: f32,
    /// `PARTICLE_BYTES * n` bytes.
    pub bytes: FrameBytes,
}

/// What [`decode`] gives back: the frame, quantized.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedFrame {
    pub step: u64,
    pub time: f64,
    pub rate: f64,
    pub kinetic_energy: f64,
    pub discharge: Option<DischargeReading>,
    pub gravity: [f32; 3],
    pub paused: bool,
    pub domain: ([f32; 3], [f32; 3]),
    pub max_speed: f32,
    /// Particle `i` of the frame is the particle of id `stride * i`.
    pub stride: u32,
    pub positions: Vec<[f32; 3]>,
    pub quats: Vec<[f32; 4]>,
    pub types: Vec<u16>,
    pub speeds: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("{0} bytes: shorter than a frame header")]
    Short(usize),
    #[error("not a blaze frame (bad magic)")]
    Magic,
    #[error("frame version {0}, this build reads {VERSION}")]
    Version(u16),
    #[error("{got} bytes for {n} particles, expected {expected}")]
    Length {
        n: usize,
        got: usize,
        expected: usize,
    },
}

fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_f32x3(out: &mut Vec<u8>, v: [f64; 3]) {
    for c in v {
        out.extend_from_slice(&(c as f32).to_le_bytes());
    }
}

impl Frame {
    /// The particles in the frame.
    pub fn n_particles(&self) -> usize {
        self.packed.as_ref().map_or(self.particles.len(), |p| p.n)
    }

    /// The largest speed, the scale of the quantized speeds.
    fn max_speed(&self) -> f32 {
        if let Some(p) = &self.packed {
            return p.max_speed;
        }
        self.particles
            .iter()
            .map(|p| p.speed)
            .filter(|s| s.is_finite())
            .fold(0.0, f32::max)
    }

    fn encode_header(&self, out: &mut Vec<u8>, max_speed: f32, stride: usize) {
        let mut flags = 0;
        if self.discharge.is_some() {
            flags |= FLAG_DISCHARGE;
        }
        if self.paused {
            flags |= FLAG_PAUSED;
        }
        let d = self.discharge.unwrap_or(DischargeReading {
            mass: 0.0,
            flow_rate: 0.0,
        });
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&flags.to_le_bytes());
        out.extend_from_slice(&self.step.to_le_bytes());
        for v in [
            self.time,
            self.rate,
            self.kinetic_energy,
            d.mass,
            d.flow_rate,
        ] {
            put_f64(out, v);
        }
        put_f32x3(out, self.domain.0);
        put_f32x3(out, self.domain.1);
        put_f32x3(out, self.gravity);
        out.extend_from_slice(&max_speed.to_le_bytes());
        // More than u32::MAX particles cannot be in a model (indices are
        // 32-bit), so the count fits.
        let n = self.n_particles().div_ceil(stride);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        out.extend_from_slice(&(stride as u32).to_le_bytes());
    }

    /// The binary encoding (module doc), every particle.
    pub fn encode(&self) -> Vec<u8> {
        self.encode_strided(1)
    }

    /// The stride that brings the encoding within `budget` bytes (1 if the
    /// whole frame fits, or the budget is below even one particle's).
    pub fn stride_for(&self, budget: usize) -> usize {
        let room = budget.saturating_sub(HEADER_BYTES) / PARTICLE_BYTES;
        self.n_particles().div_ceil(room.max(1)).max(1)
    }

    /// Every k-th particle, k the [`Frame::stride_for`] `budget`.
    pub fn encode_decimated(&self, budget: usize) -> Vec<u8> {
        self.encode_strided(self.stride_for(budget))
    }

    fn encode_strided(&self, stride: usize) -> Vec<u8> {
        if let Some(p) = &self.packed {
            return self.encode_packed(p, stride);
        }
        let n = self.particles.len().div_ceil(stride);
        let max_speed = self.max_speed();
        let bounds = (
            DVec3::from_array(self.domain.0),
            DVec3::from_array(self.domain.1),
        );
        let mut out = Vec::with_capacity(HEADER_BYTES + PARTICLE_BYTES * n);
        self.encode_header(&mut out, max_speed, stride);
        out.resize(HEADER_BYTES + PARTICLE_BYTES * n, 0);
        let arrays = &mut out[HEADER_BYTES..];
        for (k, p) in self.particles.iter().step_by(stride).enumerate() {
            let [w, x, y, z] = p.quat;
            let e = frame_entry(
                DVec3::from_array(p.pos),
                DQuat::from_xyzw(x, y, z, w),
                f64::from(p.speed),
                u32::from(p.ptype),
                bounds,
                f64::from(max_speed),
            );
            write_bytes(arrays, e.bytes_at(k, n));
        }
        out
    }

    /// [`Self::encode_strided`] of packed particles: every `stride`-th
    /// entry of each array.
    fn encode_packed(&self, p: &PackedParticles, stride: usize) -> Vec<u8> {
        let n = p.n.div_ceil(stride);
        let mut out = Vec::with_capacity(HEADER_BYTES + PARTICLE_BYTES * n);
        self.encode_header(&mut out, p.max_speed, stride);
        if stride == 1 {
            // Every entry: the arrays as they are.
            out.extend_from_slice(p.bytes.get(..PARTICLE_BYTES * n).unwrap_or(&[]));
            return out;
        }
        let mut at = 0;
        for width in [6, 4, 2, 2] {
            let array = p.bytes.get(at..at + width * p.n).unwrap_or(&[]);
            for entry in array.chunks(width).step_by(stride) {
                out.extend_from_slice(entry);
            }
            at += width * p.n;
        }
        out
    }
}

/// Reads an encoded frame the way the page does.
pub fn decode(bytes: &[u8]) -> Result<DecodedFrame, FrameError> {
    if bytes.len() < HEADER_BYTES {
        return Err(FrameError::Short(bytes.len()));
    }
    let r = Reader(bytes);
    if bytes[..4] != MAGIC {
        return Err(FrameError::Magic);
    }
    let version = r.u16(4);
    if version != VERSION {
        return Err(FrameError::Version(version));
    }
    let flags = r.u16(6);
    let n = r.u32(96) as usize;
    let expected = HEADER_BYTES + PARTICLE_BYTES * n;
    if bytes.len() != expected {
        return Err(FrameError::Length {
            n,
            got: bytes.len(),
            expected,
        });
    }
    let (lo, hi) = (r.f32x3(56), r.f32x3(68));
    let max_speed = r.f32(92);
    let pos_at = HEADER_BYTES;
    let quat_at = pos_at + 6 * n;
    let type_at = quat_at + 4 * n;
    let speed_at = type_at + 2 * n;
    let positions = (0..n)
        .map(|i| {
            let q = |a: usize| f32::from(r.u16(pos_at + 6 * i + 2 * a)) / STEPS_U16 as f32;
            [0, 1, 2].map(|a| lo[a] + q(a) * (hi[a] - lo[a]))
        })
        .collect();
    let quats = (0..n)
        .map(|i| {
            let q = [0, 1, 2, 3].map(|c| f32::from(bytes[quat_at + 4 * i + c] as i8) / 127.0);
            let len = q
                .iter()
                .map(|c| c * c)
                .sum::<f32>()
                .sqrt()
                .max(f32::MIN_POSITIVE);
            q.map(|c| c / len)
        })
        .collect();
    Ok(DecodedFrame {
        step: r.u64(8),
        time: r.f64(16),
        rate: r.f64(24),
        kinetic_energy: r.f64(32),
        discharge: (flags & FLAG_DISCHARGE != 0).then(|| DischargeReading {
            mass: r.f64(40),
            flow_rate: r.f64(48),
        }),
        gravity: r.f32x3(80),
        paused: flags & FLAG_PAUSED != 0,
        domain: (lo, hi),
        max_speed,
        stride: r.u32(100),
        positions,
        quats,
        types: (0..n).map(|i| r.u16(type_at + 2 * i)).collect(),
        speeds: (0..n)
            .map(|i| f32::from(r.u16(speed_at + 2 * i)) / STEPS_U16 as f32 * max_speed)
            .collect(),
    })
}

/// Little-endian reads at offsets that [`decode`] has bounds-checked.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut b = [0; N];
        if let Some(s) = self.0.get(at..at + N) {
            b.copy_from_slice(s);
        }
        b
    }
    fn u16(&self, at: usize) -> u16 {
        u16::from_le_bytes(self.take(at))
    }
    fn u32(&self, at: usize) -> u32 {
        u32::from_le_bytes(self.take(at))
    }
    fn u64(&self, at: usize) -> u64 {
        u64::from_le_bytes(self.take(at))
    }
    fn f32(&self, at: usize) -> f32 {
        f32::from_le_bytes(self.take(at))
    }
    fn f64(&self, at: usize) -> f64 {
        f64::from_le_bytes(self.take(at))
    }
    fn f32x3(&self, at: usize) -> [f32; 3] {
        [self.f32(at), self.f32(at + 4), self.f32(at + 8)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Frame {
        let particles = (0..50)
            .map(|i| {
                let t = i as f64 * 0.37;
                let half = 0.5 * t;
                let axis = [t.cos(), t.sin(), 0.3];
                let al = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
                FrameParticle {
                    pos: [
                        0.1 * t.sin() + 0.1,
                        0.05 + 0.002 * i as f64,
                        0.3 * (i as f64 / 50.0),
                    ],
                    quat: [
                        half.cos() * if i % 2 == 0 { 1.0 } else { -1.0 },
                        half.sin() * axis[0] / al,
                        half.sin() * axis[1] / al,
                        half.sin() * axis[2] / al,
                    ],
                    ptype: if i == 7 { HIDDEN_TYPE } else { (i % 3) as u16 },
                    speed: 0.1 * i as f32,
                }
            })
            .collect();
        Frame {
            step: 123_456_789_012,
            time: 0.25,
            rate: 3.5e7,
            kinetic_energy: 1.25e-3,
            discharge: Some(DischargeReading {
                mass: 0.5,
                flow_rate: 2.0,
            }),
            gravity: [0.0, 1.0, -9.81],
            paused: true,
            domain: ([0.0, 0.0, 0.0], [0.2, 0.2, 0.4]),
            particles,
            packed: None,
        }
    }

    #[test]
    fn round_trip_within_quantization() {
        let f = sample();
        let bytes = f.encode();
        assert_eq!(
            bytes.len(),
            HEADER_BYTES + PARTICLE_BYTES * f.particles.len()
        );
        let d = decode(&bytes).unwrap();
        assert_eq!(d.step, f.step);
        assert_eq!(
            (d.time, d.rate, d.kinetic_energy),
            (f.time, f.rate, f.kinetic_energy)
        );
        assert_eq!(d.discharge, f.discharge);
        assert!(d.paused);
        assert_eq!(d.gravity, [0.0, 1.0, -9.81]);
        assert_eq!(d.types[7], HIDDEN_TYPE);
        for (i, p) in f.particles.iter().enumerate() {
            for a in 0..3 {
                let span = f.domain.1[a] - f.domain.0[a];
                let err = (f64::from(d.positions[i][a]) - p.pos[a]).abs();
                assert!(
                    err <= span / 65535.0 * 0.51 + 1e-7,
                    "particle {i} axis {a}: {err}"
                );
            }
            // q and -q are one rotation: compare |q . q'|.
            let dot: f64 = (0..4).map(|c| p.quat[c] * f64::from(d.quats[i][c])).sum();
            assert!(dot.abs() > 0.9995, "particle {i}: |q.q'| = {}", dot.abs());
            assert!(d.quats[i][0] >= 0.0);
            assert!((d.speeds[i] - p.speed).abs() <= d.max_speed / 65535.0 + 1e-6);
            assert_eq!(d.types[i], p.ptype);
        }
    }

    /// A frame whose particles came packed encodes, whole and decimated,
    /// byte for byte as the same particles encoded from their rows.
    #[test]
    fn packed_particles_encode_as_their_rows() {
        let f = sample();
        let whole = f.encode();
        let n = f.particles.len();
        let packed = Frame {
            particles: Vec::new(),
            packed: Some(PackedParticles {
                n,
                max_speed: decode(&whole).unwrap().max_speed,
                bytes: whole[HEADER_BYTES..].to_vec().into(),
            }),
            ..f.clone()
        };
        assert_eq!(packed.n_particles(), n);
        assert_eq!(packed.encode(), whole);
        let budget = HEADER_BYTES + PARTICLE_BYTES * 12;
        assert_eq!(packed.stride_for(budget), 5);
        assert_eq!(packed.encode_decimated(budget), f.encode_decimated(budget));
    }

    #[test]
    fn a_decimated_frame_is_every_kth_particle_within_the_budget() {
        let f = sample();
        let budget = HEADER_BYTES + PARTICLE_BYTES * 12;
        assert_eq!(f.stride_for(budget), 5, "50 particles in room for 12");
        let bytes = f.encode_decimated(budget);
        assert!(bytes.len() <= budget);
        let d = decode(&bytes).unwrap();
        assert_eq!((d.stride, d.types.len()), (5, 10));
        let full = decode(&f.encode()).unwrap();
        assert_eq!(full.stride, 1);
        for (i, p) in d.positions.iter().enumerate() {
            assert_eq!(
                *p,
                full.positions[5 * i],
                "particle {i} is not id {}",
                5 * i
            );
            assert_eq!(d.types[i], full.types[5 * i]);
        }
        assert_eq!(f.stride_for(usize::MAX), 1);
    }

    #[test]
    fn positions_outside_the_domain_clamp_to_its_faces() {
        let mut f = sample();
        f.particles[0].pos = [-1.0, 5.0, f64::NAN];
        let d = decode(&f.encode()).unwrap();
        assert_eq!(d.positions[0], [0.0, 0.2, 0.0]);
    }

    #[test]
    fn truncated_or_foreign_bytes_are_refused() {
        let bytes = sample().encode();
        assert!(matches!(
            decode(&bytes[..bytes.len() - 1]),
            Err(FrameError::Length { .. })
        ));
        assert_eq!(decode(&bytes[..10]), Err(FrameError::Short(10)));
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert_eq!(decode(&bad), Err(FrameError::Magic));
    }

    #[test]
    fn a_removed_particle_is_hidden() {
        let row = ParticleRow {
            id: 3,
            ptype: 1 | (1 << 31),
            pos: [0.0; 3],
            vel: [3.0, 4.0, 0.0],
            quat: [1.0, 0.0, 0.0, 0.0],
            angvel: [0.0; 3],
        };
        let p = FrameParticle::from_row(&row);
        assert_eq!(p.ptype, HIDDEN_TYPE);
        assert_eq!(p.speed, 5.0);
        assert_eq!(
            FrameParticle::from_row(&ParticleRow { ptype: 2, ..row }).ptype,
            2
        );
    }
}
