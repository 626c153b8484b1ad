//! `checkpoint.bin`: everything the next step depends on, as the backend
//! holds it, so that a resumed run equals the unbroken one bit for bit.
//!
//! `final.csv` is a readable state, not an exact one: positions are written
//! as compensated sums to ten digits, and it lacks the previous
//! acceleration (velocity Verlet's `a_(k-1)`), the slot order the contact
//! sums run in (the grid's sort is stable, by cell and then by slot) and
//! the contact store. A checkpoint keeps, per state slot and in slot order,
//! every state array in the run's own precision, the contact sums of the
//! last force evaluation (the statistics read them), the contact store's
//! records at their places in their rows, and the guard's energy balance.
//!
//! Without a neighbour list a checkpoint is taken only at a step after
//! which the grid is rebuilt (a multiple of `simulation.sort_interval`),
//! so a resumed backend needs no grid of its own until its first step
//! sorts, exactly as the unbroken run's did. With one, at any step: the
//! checkpoint keeps the positions the rows were built at, from which the
//! resumed backend rebuilds the grid's cells (without a sort: the slots
//! are in their order) and the rows as they were. It is written under a temporary name, synced and renamed,
//! so a kill at any moment leaves the previous checkpoint or the new one,
//! never a torn file; a checksum at its end finds a file damaged since.
//!
//! Layout (little-endian): magic `BLAZECK1`, then the header (version,
//! bytes per real, particles, store slots, store records, step, dt,
//! gravity, guard balance), then per slot the state, per slot the sums,
//! then the store's records (flat index and record), then the count of
//! build positions (0 without a neighbour list, else one per slot) and
//! the positions, then an FNV-1a hash of everything before it. Reals are
//! written in the run's precision. Version 1 had no build positions.

use std::io::Write;
use std::path::Path;

use blaze_kernels::contact_model::ContactHistory;
use blaze_kernels::forces::ContactSum;
use blaze_kernels::history::NO_PARTNER;
use blaze_kernels::math::{to_f64x3, v3};
use blaze_kernels::{Rotation, Scalar, Q, V3};

use crate::engine::state::State;
use crate::error::{Error, Result};

/// A checkpoint's name in a run's directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
const MAGIC: &[u8; 8] = b"BLAZECK1";
const VERSION: u32 = 2;

/// One state slot, in f64 (exact for an f32 run's values).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlotState {
    pub pos: [f64; 3],
    pub carry: [f64; 3],
    pub vel: [f64; 3],
    pub acc: [f64; 3],
    /// (w, x, y, z)
    pub quat: [f64; 4],
    pub angvel: [f64; 3],
    pub ptype: u32,
    pub id: u32,
}

/// One slot's contact sums of the last force evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlotSums {
    pub force: [f64; 3],
    pub torque: [f64; 3],
    pub contacts: u32,
    pub wall_contacts: u32,
    pub max_overlap: f64,
    pub near_parallel: u32,
}

/// The guard's energy balance (kinetic and potential energy it started
/// from): a resumed run's guard goes on with the unbroken run's bound.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuardBalance {
    pub ke0: f64,
    pub pe0: f64,
    pub scale: f64,
}

/// A backend's whole state after a step.
#[derive(Clone, Default, PartialEq)]
pub struct Checkpoint {
    /// Steps done.
    pub step: u64,
    /// Bytes per real of the run: 4 (f32) or 8 (f64).
    pub width: u32,
    pub dt: f64,
    /// Gravity as the run had it (a steered run's may differ from the
    /// scene's).
    pub gravity: [f64; 3],
    pub guard: GuardBalance,
    /// Contact-store slots per particle (0: no store).
    pub slots: u32,
    pub particles: Vec<SlotState>,
    pub sums: Vec<SlotSums>,
    /// The store's occupied records: (slot * slots + place, record).
    pub store: Vec<(u64, ContactHistory<f64>)>,
    /// Per slot, the position the neighbour list was built at (empty
    /// without a list).
    pub built: Vec<[f64; 3]>,
}

impl std::fmt::Debug for Checkpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Checkpoint {{ step: {}, f{}, {} particles, {} contact records }}",
            self.step,
            self.width * 8,
            self.particles.len(),
            self.store.len()
        )
    }
}

/// What a backend hands over for a checkpoint, in its own precision.
pub struct Capture<'a, R: Scalar> {
    pub step: u64,
    pub dt: f64,
    pub gravity: [f64; 3],
    pub state: &'a State<R>,
    pub sums: &'a [ContactSum<R>],
    /// The store's current rows and their slots per particle.
    pub store: Option<(&'a [ContactHistory<R>], u32)>,
    /// The neighbour list's build positions.
    pub built: Option<&'a [V3<R>]>,
}

impl Checkpoint {
    /// The checkpoint of a backend's state (the guard's balance is the run
    /// loop's to fill in).
    pub fn capture<R: Scalar>(c: Capture<'_, R>) -> Self {
        let s = c.state;
        let particles = (0..s.len())
            .map(|i| {
                let q = s.quat[i].wxyz();
                SlotState {
                    pos: to_f64x3::<R>(s.pos[i]),
                    carry: to_f64x3::<R>(s.pos_carry[i]),
                    vel: to_f64x3::<R>(s.vel[i]),
                    acc: to_f64x3::<R>(s.acc[i]),
                    quat: q.map(|x| x.to_f64()),
                    angvel: to_f64x3::<R>(s.angvel[i]),
                    ptype: s.ptype[i],
                    id: s.id[i],
                }
            })
            .collect();
        let sums = c
            .sums
            .iter()
            .map(|m| SlotSums {
                force: to_f64x3::<R>(m.force),
                torque: to_f64x3::<R>(m.torque),
                contacts: m.contacts,
                wall_contacts: m.wall_contacts,
                max_overlap: m.max_overlap.to_f64(),
                near_parallel: m.near_parallel,
            })
            .collect();
        let (store, slots) = match c.store {
            None => (Vec::new(), 0),
            Some((rows, slots)) => (occupied(rows), slots),
        };
        Checkpoint {
            step: c.step,
            width: std::mem::size_of::<R>() as u32,
            dt: c.dt,
            gravity: c.gravity,
            guard: GuardBalance::default(),
            slots,
            particles,
            sums,
            store,
            built: c
                .built
                .map(|b| b.iter().map(|&p| to_f64x3::<R>(p)).collect())
                .unwrap_or_default(),
        }
    }

    /// The neighbour list's build positions, in slot order.
    pub fn built_positions<R: Scalar>(&self) -> Vec<V3<R>> {
        self.built.iter().map(|&p| v3::<R>(p)).collect()
    }

    /// The state arrays, in slot order.
    pub fn state<R: Scalar>(&self) -> State<R> {
        let p = &self.particles;
        State {
            pos: p.iter().map(|s| v3::<R>(s.pos)).collect(),
            pos_carry: p.iter().map(|s| v3::<R>(s.carry)).collect(),
            vel: p.iter().map(|s| v3::<R>(s.vel)).collect(),
            acc: p.iter().map(|s| v3::<R>(s.acc)).collect(),
            quat: p
                .iter()
                .map(|s| {
                    let [w, x, y, z] = s.quat.map(R::lit);
                    Q::<R>::from_wxyz(w, x, y, z)
                })
                .collect(),
            angvel: p.iter().map(|s| v3::<R>(s.angvel)).collect(),
            ptype: p.iter().map(|s| s.ptype).collect(),
            id: p.iter().map(|s| s.id).collect(),
        }
    }

    /// The contact sums, in slot order.
    pub fn sums<R: Scalar>(&self) -> Vec<ContactSum<R>> {
        self.sums
            .iter()
            .map(|m| ContactSum {
                force: v3::<R>(m.force),
                torque: v3::<R>(m.torque),
                contacts: m.contacts,
                wall_contacts: m.wall_contacts,
                max_overlap: R::lit(m.max_overlap),
                near_parallel: m.near_parallel,
                // Read only by the step that writes it anew (where the
                // world pass goes on in the store's row, and the
                // overflow count): a checkpoint need not carry it.
                near: 0,
            })
            .collect()
    }

    /// The store's rows (`slots` records per state slot), each record at
    /// its place.
    pub fn store_rows<R: Scalar>(&self) -> Vec<ContactHistory<R>> {
        let mut rows = vec![ContactHistory::<R>::ZERO; self.particles.len() * self.slots as usize];
        for (k, h) in &self.store {
            if let Some(r) = rows.get_mut(*k as usize) {
                *r = ContactHistory {
                    shear: v3::<R>(to_f64x3::<f64>(h.shear)),
                    roll: v3::<R>(to_f64x3::<f64>(h.roll)),
                    twist: R::lit(h.twist),
                    partner: h.partner,
                };
            }
        }
        rows
    }

    /// Writes the checkpoint to `path` atomically: a temporary file in the
    /// same directory, synced, then renamed over `path`.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.encode();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.partial"));
        let err = |p: &Path| {
            let p = p.to_path_buf();
            move |source| Error::Write { path: p, source }
        };
        let mut f = std::fs::File::create(&tmp).map_err(err(&tmp))?;
        f.write_all(&bytes).map_err(err(&tmp))?;
        f.sync_all().map_err(err(&tmp))?;
        std::fs::rename(&tmp, path).map_err(err(path))?;
        // The rename itself lasts once the directory is synced.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }

    /// Reads a checkpoint; the error names the file and what is wrong.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::SceneSyntax {
            file: path.display().to_string(),
            message: format!("cannot read the checkpoint: {e}"),
        })?;
        Self::decode(&bytes).map_err(|message| Error::SceneSyntax {
            file: path.display().to_string(),
            message,
        })
    }

    /// The file's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer {
            out: Vec::with_capacity(64 + self.particles.len() * 30 * self.width as usize),
            width: self.width,
        };
        w.out.extend_from_slice(MAGIC);
        w.u32(VERSION);
        w.u32(self.width);
        w.u64(self.particles.len() as u64);
        w.u32(self.slots);
        w.u64(self.store.len() as u64);
        w.u64(self.step);
        w.f64(self.dt);
        self.gravity.iter().for_each(|&g| w.f64(g));
        [self.guard.ke0, self.guard.pe0, self.guard.scale]
            .iter()
            .for_each(|&g| w.f64(g));
        for p in &self.particles {
            [p.pos, p.carry, p.vel, p.acc]
                .iter()
                .for_each(|a| w.reals(a));
            w.reals(&p.quat);
            w.reals(&p.angvel);
            w.u32(p.ptype);
            w.u32(p.id);
        }
        for m in &self.sums {
            w.reals(&m.force);
            w.reals(&m.torque);
            w.u32(m.contacts);
            w.u32(m.wall_contacts);
            w.reals(&[m.max_overlap]);
            w.u32(m.near_parallel);
        }
        for (k, h) in &self.store {
            w.u64(*k);
            w.reals(&to_f64x3::<f64>(h.shear));
            w.reals(&to_f64x3::<f64>(h.roll));
            w.reals(&[h.twist]);
            w.u32(h.partner);
        }
        w.u64(self.built.len() as u64);
        self.built.iter().for_each(|p| w.reals(p));
        let hash = fnv1a(&w.out);
        w.u64(hash);
        w.out
    }

    /// The checkpoint in `bytes`, or what is wrong with them.
    pub fn decode(bytes: &[u8]) -> std::result::Result<Self, String> {
        let (body, tail) = bytes
            .split_last_chunk::<8>()
            .ok_or("shorter than a checkpoint's header")?;
        if body.get(..8) != Some(&MAGIC[..]) {
            return Err("not a blaze checkpoint (no BLAZECK1 at its start)".into());
        }
        if fnv1a(body) != u64::from_le_bytes(*tail) {
            return Err("damaged: its checksum does not match (a copy cut short?)".into());
        }
        let mut r = Reader {
            bytes: body,
            at: 8,
            width: 8,
        };
        let version = r.u32()?;
        if !(1..=VERSION).contains(&version) {
            return Err(format!(
                "version {version}; this blaze reads versions 1 to {VERSION}"
            ));
        }
        r.width = r.u32()?;
        if r.width != 4 && r.width != 8 {
            return Err(format!("{} bytes per real; expected 4 or 8", r.width));
        }
        let w = u64::from(r.width);
        let count = r.u64()?;
        // A slot's state and sums: 26 reals and 5 integers.
        let n = r.len(count, 26 * w + 20)?;
        let slots = r.u32()?;
        let count = r.u64()?;
        let records = r.len(count, 12 + 7 * w)?;
        let (step, dt) = (r.u64()?, r.f64()?);
        let gravity = r.reals_f64::<3>()?;
        let [ke0, pe0, scale] = r.reals_f64::<3>()?;
        let particles = (0..n)
            .map(|_| r.slot_state())
            .collect::<std::result::Result<_, _>>()?;
        let sums = (0..n)
            .map(|_| r.slot_sums())
            .collect::<std::result::Result<_, _>>()?;
        let store = (0..records)
            .map(|_| r.record(n as u64 * u64::from(slots)))
            .collect::<std::result::Result<_, _>>()?;
        let built = match version {
            1 => Vec::new(),
            _ => {
                let count = r.u64()?;
                if count != 0 && count != n as u64 {
                    return Err(format!(
                        "{count} build positions for {n} particles (0 or one each)"
                    ));
                }
                let count = r.len(count, 3 * w)?;
                (0..count)
                    .map(|_| r.reals::<3>())
                    .collect::<std::result::Result<_, _>>()?
            }
        };
        if r.at != body.len() {
            return Err(format!("{} bytes after the last record", body.len() - r.at));
        }
        Ok(Checkpoint {
            step,
            width: r.width,
            dt,
            gravity,
            guard: GuardBalance { ke0, pe0, scale },
            slots,
            particles,
            sums,
            store,
            built,
        })
    }
}

/// The occupied records of a store's rows, with their flat places.
fn occupied<R: Scalar>(rows: &[ContactHistory<R>]) -> Vec<(u64, ContactHistory<f64>)> {
    rows.iter()
        .enumerate()
        .filter(|(_, h)| h.partner != NO_PARTNER)
        .map(|(k, h)| {
            let rec = ContactHistory {
                shear: v3::<f64>(to_f64x3::<R>(h.shear)),
                roll: v3::<f64>(to_f64x3::<R>(h.roll)),
                twist: h.twist.to_f64(),
                partner: h.partner,
            };
            (k as u64, rec)
        })
        .collect()
}

/// 64-bit FNV-1a: finds a truncated or altered file (not an adversary).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

struct Writer {
    out: Vec<u8>,
    width: u32,
}

impl Writer {
    fn u32(&mut self, x: u32) {
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn u64(&mut self, x: u64) {
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.out.extend_from_slice(&x.to_le_bytes());
    }
    /// Reals in the run's precision (exact: each came from it).
    fn reals(&mut self, xs: &[f64]) {
        for &x in xs {
            match self.width {
                4 => self.out.extend_from_slice(&(x as f32).to_le_bytes()),
                _ => self.f64(x),
            }
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    width: u32,
}

impl Reader<'_> {
    fn take<const K: usize>(&mut self) -> std::result::Result<[u8; K], String> {
        let b = self
            .bytes
            .get(self.at..self.at + K)
            .and_then(|s| <[u8; K]>::try_from(s).ok())
            .ok_or_else(|| format!("ends at byte {} inside a record", self.bytes.len()))?;
        self.at += K;
        Ok(b)
    }
    fn u32(&mut self) -> std::result::Result<u32, String> {
        self.take::<4>().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> std::result::Result<u64, String> {
        self.take::<8>().map(u64::from_le_bytes)
    }
    fn f64(&mut self) -> std::result::Result<f64, String> {
        self.take::<8>().map(f64::from_le_bytes)
    }
    /// A count whose records (`bytes_each` at least) must fit in the file.
    fn len(&self, count: u64, bytes_each: u64) -> std::result::Result<usize, String> {
        let room = (self.bytes.len() - self.at) as u64;
        match count.checked_mul(bytes_each) {
            Some(b) if b <= room => Ok(count as usize),
            _ => Err(format!(
                "claims {count} records, more than its {room} bytes hold"
            )),
        }
    }
    fn real(&mut self) -> std::result::Result<f64, String> {
        match self.width {
            4 => self.take::<4>().map(|b| f64::from(f32::from_le_bytes(b))),
            _ => self.f64(),
        }
    }
    fn reals<const K: usize>(&mut self) -> std::result::Result<[f64; K], String> {
        let mut a = [0.0; K];
        for x in &mut a {
            *x = self.real()?;
        }
        Ok(a)
    }
    fn reals_f64<const K: usize>(&mut self) -> std::result::Result<[f64; K], String> {
        let mut a = [0.0; K];
        for x in &mut a {
            *x = self.f64()?;
        }
        Ok(a)
    }
    fn slot_state(&mut self) -> std::result::Result<SlotState, String> {
        Ok(SlotState {
            pos: self.reals()?,
            carry: self.reals()?,
            vel: self.reals()?,
            acc: self.reals()?,
            quat: self.reals()?,
            angvel: self.reals()?,
            ptype: self.u32()?,
            id: self.u32()?,
        })
    }
    fn slot_sums(&mut self) -> std::result::Result<SlotSums, String> {
        Ok(SlotSums {
            force: self.reals()?,
            torque: self.reals()?,
            contacts: self.u32()?,
            wall_contacts: self.u32()?,
            max_overlap: self.real()?,
            near_parallel: self.u32()?,
        })
    }
    fn record(&mut self, places: u64) -> std::result::Result<(u64, ContactHistory<f64>), String> {
        let k = self.u64()?;
        if k >= places {
            return Err(format!(
                "a contact record at place {k}, beyond the store's {places}"
            ));
        }
        let [sx, sy, sz] = self.reals()?;
        let [rx, ry, rz] = self.reals()?;
        let twist = self.real()?;
        let partner = self.u32()?;
        Ok((
            k,
            ContactHistory {
                shear: glam::DVec3::new(sx, sy, sz),
                roll: glam::DVec3::new(rx, ry, rz),
                twist,
                partner,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(width: u32) -> Checkpoint {
        let slot = |i: u32| SlotState {
            pos: [0.1 * f64::from(i), -2.5, 1e-7],
            carry: [1e-9, 0.0, -3e-10],
            vel: [1.5, -0.25, 3.0],
            acc: [0.0, 0.0, -9.81],
            quat: [1.0, 0.0, 0.0, 0.0],
            angvel: [0.5, 0.25, -0.125],
            ptype: i % 2,
            id: 2 - i,
        };
        let h = ContactHistory {
            shear: glam::DVec3::new(1e-6, -2e-6, 0.0),
            roll: glam::DVec3::ZERO,
            twist: 0.0,
            partner: 3,
        };
        Checkpoint {
            step: 12_345,
            width,
            dt: 1e-5,
            gravity: [0.0, 0.0, -9.81],
            guard: GuardBalance {
                ke0: 1.0,
                pe0: -2.0,
                scale: 3.0,
            },
            slots: 4,
            particles: (0..3).map(slot).collect(),
            sums: vec![SlotSums::default(); 3],
            store: vec![(1, h), (9, h)],
            built: (0..3).map(|i| [0.25 * f64::from(i), -2.5, 0.5]).collect(),
        }
    }

    /// The values of a run in f64 come back as they went in; an f32 run's
    /// values are f32 (exact in f64), and come back as f32.
    #[test]
    fn a_checkpoint_reads_back_what_was_written() {
        let c = sample(8);
        assert_eq!(Checkpoint::decode(&c.encode()), Ok(c));
        let f32s = |x: f64| f64::from(x as f32);
        let mut c = sample(4);
        for p in &mut c.particles {
            for a in [
                &mut p.pos,
                &mut p.carry,
                &mut p.vel,
                &mut p.acc,
                &mut p.angvel,
            ] {
                *a = a.map(f32s);
            }
            p.quat = p.quat.map(f32s);
        }
        for (_, h) in &mut c.store {
            h.shear = glam::DVec3::from(to_f64x3::<f64>(h.shear).map(f32s));
        }
        assert_eq!(Checkpoint::decode(&c.encode()), Ok(c));
    }

    /// A version-1 file (before the neighbour list) reads as a checkpoint
    /// without build positions; a count of them that is neither 0 nor one
    /// per slot is refused.
    #[test]
    fn a_version_1_checkpoint_still_reads() {
        let c = Checkpoint {
            built: Vec::new(),
            ..sample(8)
        };
        let v2 = c.encode();
        // Drop the hash and the build positions' count (0), say version 1.
        let mut v1 = v2[..v2.len() - 16].to_vec();
        v1[8..12].copy_from_slice(&1u32.to_le_bytes());
        let hash = fnv1a(&v1);
        v1.extend_from_slice(&hash.to_le_bytes());
        assert_eq!(Checkpoint::decode(&v1), Ok(c));
        let two = Checkpoint {
            built: vec![[0.0; 3]; 2],
            ..sample(8)
        };
        let e = Checkpoint::decode(&two.encode());
        assert!(e.is_err_and(|e| e.contains("2 build positions for 3")));
    }

    #[test]
    fn a_cut_or_altered_checkpoint_is_refused() {
        let bytes = sample(4).encode();
        let cut = Checkpoint::decode(&bytes[..bytes.len() - 5]);
        assert!(cut.is_err_and(|e| e.contains("checksum")));
        let mut flipped = bytes.clone();
        flipped[40] ^= 1;
        assert!(Checkpoint::decode(&flipped).is_err_and(|e| e.contains("checksum")));
        assert!(Checkpoint::decode(b"not a checkpoint at all").is_err());
    }
}
