//! Memory estimates: the bytes a model's run allocates on the host and on
//! the device (the state and its sorted copy, the grid, the contact sums,
//! the contact store, the narrow phase's candidate rows, the neighbour
//! list), and the bytes
//! the resolver needs to place a scene's particles, each compared with
//! the memory available before anything is allocated. A scene that does
//! not fit is refused as input (exit 2) with the estimate and what there
//! is, instead of aborting on a failed allocation.
//!
//! The host's available memory is `/proc/meminfo`'s `MemAvailable`, capped
//! by the environment variable `BLAZE_MEMORY_LIMIT` (bytes) where set; on
//! a system without `/proc/meminfo` and no limit, nothing is refused. The
//! device's memory is not queried: the CUDA backend reports a failed
//! allocation itself.

use std::mem::size_of;
use std::sync::atomic::{AtomicU64, Ordering};

use blaze_kernels::contact_model::ContactHistory;
use blaze_kernels::forces::{ContactSum, PairForce, MAX_CANDIDATES};
use blaze_kernels::neighbours::ROW_WIDTH;
use blaze_kernels::{CellKey, Scalar, Q, V3};

use crate::backend::ParticleRow;
use crate::engine::model::{Model, ParticleInit};
use crate::engine::sim::{Device, Precision};
use crate::error::{Error, Result};

/// A limit set in the process (the fuzzer's), 0 for none.
static LIMIT: AtomicU64 = AtomicU64::new(0);

/// Caps the memory this process counts as available (0: no cap), so that
/// a test or the fuzzer refuses large scenes without allocating them.
#[doc(hidden)]
pub fn set_limit(bytes: u64) {
    LIMIT.store(bytes, Ordering::Relaxed);
}

/// The bytes of host memory available, if known.
pub fn available_host() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let os = meminfo.as_deref().and_then(mem_available);
    let env = std::env::var("BLAZE_MEMORY_LIMIT")
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok());
    let set = Some(LIMIT.load(Ordering::Relaxed)).filter(|&b| b > 0);
    [os, env, set].into_iter().flatten().min()
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// What a run needs, in bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Estimate {
    pub host: u64,
    /// 0 for a run on the CPU.
    pub device: u64,
}

/// Per-particle bytes of one copy of the structure-of-arrays state.
fn state_bytes<R: Scalar>() -> u64 {
    (6 * size_of::<V3<R>>() + size_of::<Q<R>>() + 2 * size_of::<u32>()) as u64
}

/// Per-particle bytes of the contact store: last step's rows and this
/// step's, `contact_slots` records each.
fn store_bytes<R: Scalar>(model: &Model) -> u64 {
    if model.flags.history {
        2 * model.contact_slots as u64 * size_of::<ContactHistory<R>>() as u64
    } else {
        0
    }
}

/// Per-particle bytes of the split narrow phase's candidate rows and
/// their forces.
fn split_bytes<R: Scalar>(model: &Model) -> u64 {
    if crate::backend::cpu::splits(model) {
        (MAX_CANDIDATES * (size_of::<u32>() + size_of::<PairForce<R>>()) + size_of::<u32>()) as u64
    } else {
        0
    }
}

/// Per-particle bytes of the neighbour list: a row, its count and the
/// build position.
fn list_bytes<R: Scalar>(model: &Model) -> u64 {
    if model.lists() {
        ((ROW_WIDTH as usize + 1) * size_of::<u32>() + size_of::<V3<R>>()) as u64
    } else {
        0
    }
}

/// Per-particle bytes of a backend in precision `R`: the state and its
/// sorted copy, the sums, the grid's keys, order and sort pairs, the
/// store, the candidates and the neighbour list.
fn per_particle<R: Scalar>(model: &Model) -> u64 {
    let grid = (2 * size_of::<CellKey>() + 2 * size_of::<u32>()) as u64;
    2 * state_bytes::<R>()
        + size_of::<ContactSum<R>>() as u64
        + grid
        + store_bytes::<R>(model)
        + split_bytes::<R>(model)
        + list_bytes::<R>(model)
}

/// Per-particle bytes of a snapshot's rows, which the outputs take on the
/// host (never on the device).
const ROW_BYTES: u64 = size_of::<ParticleRow>() as u64;

/// The grid's cell tables (start and end, and on the device the counts).
fn cell_bytes(model: &Model, tables: u64) -> u64 {
    let cap = crate::engine::grid::cell_cap(model.n_particles());
    tables.saturating_mul(4).saturating_mul(cap)
}

/// The bytes a run of `model` on `device` in `precision` allocates.
pub fn estimate(model: &Model, device: Device, precision: Precision) -> Estimate {
    let n = model.n_particles() as u64;
    let cpu = match precision {
        Precision::F32 => per_particle::<f32>(model),
        Precision::F64 => per_particle::<f64>(model),
    };
    match device {
        Device::Cpu | Device::Auto => Estimate {
            host: n
                .saturating_mul(cpu + ROW_BYTES)
                .saturating_add(cell_bytes(model, 2)),
            device: 0,
        },
        Device::Gpu => Estimate {
            // The host keeps a state to upload and read back, and a grid.
            host: n
                .saturating_mul(state_bytes::<f32>() + ROW_BYTES)
                .saturating_add(cell_bytes(model, 2)),
            device: n
                .saturating_mul(per_particle::<f32>(model))
                .saturating_add(cell_bytes(model, 3)),
        },
    }
}

/// Bytes in words: "1.23 GB", "4.5 MB".
pub fn words(bytes: u64) -> String {
    if bytes >= 1_000_000_000 {
        format!("{:.2} GB", bytes as f64 / 1e9)
    } else {
        format!("{:.1} MB", bytes as f64 / 1e6)
    }
}

fn too_big(file: &str, n: u64, need: u64, have: u64, what: &str) -> Error {
    Error::SceneValue {
        file: file.to_string(),
        field: "particles".into(),
        value: format!("{n} particles"),
        reason: format!(
            "{what} needs about {} of host memory, but {} is available",
            words(need),
            words(have)
        ),
    }
}

/// Refuses a model whose run would not fit in the host's memory.
pub fn check_fits(model: &Model, device: Device, precision: Precision) -> Result<()> {
    let need = estimate(model, device, precision).host;
    match available_host() {
        Some(have) if need > have => Err(too_big(
            &model.source,
            model.n_particles() as u64,
            need,
            have,
            "the run",
        )),
        _ => Ok(()),
    }
}

/// Bytes the resolver allocates to place `n` particles: each initial
/// state and the block it came from, and the copy the model keeps.
pub fn placement_bytes(n: u64) -> u64 {
    let each = 2 * size_of::<ParticleInit>() + size_of::<(usize, u64)>();
    n.saturating_mul(each as u64)
}

/// Refuses to place `n` particles that would not fit in the host's memory
/// (checked before the resolver allocates them).
pub fn check_placement(file: &str, n: u64) -> Result<()> {
    let need = placement_bytes(n);
    match available_host() {
        Some(have) if need > have => Err(too_big(file, n, need, have, "placing them")),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::builder::{Contact, Particles, SceneBuilder, Wall};
    use crate::scene::{parse_scene, LoadOptions};

    /// 1,000 beads with a tangential spring and `slots` store slots.
    fn beads(slots: u64) -> Model {
        let text = SceneBuilder::new()
            .dt_auto()
            .steps(10)
            .contact_slots(slots)
            .material("glass")
            .contact(
                "glass",
                "glass",
                Contact::linear(1e4)
                    .restitution(0.5)
                    .friction(0.3)
                    .history(),
            )
            .sphere_type("bead", 0.005, 2500.0, "glass")
            .wall(Wall::boxed([0.0; 3], [0.2; 3], "glass"))
            .particles(Particles::grid("bead", [0.01; 3], 0.012, [10, 10, 10]))
            .to_toml();
        parse_scene(&text, "beads.toml", &LoadOptions::default()).expect("the scene loads")
    }

    /// The store's share of the estimate is two rows of `slots` records a
    /// particle, on the host for the CPU and on the device for the GPU.
    #[test]
    fn the_contact_store_counts_two_rows_of_slots() {
        let (a, b) = (beads(16), beads(48));
        let row = 1000 * 2 * 32 * size_of::<ContactHistory<f32>>() as u64;
        let cpu = |m: &Model| estimate(m, Device::Cpu, Precision::F32);
        let gpu = |m: &Model| estimate(m, Device::Gpu, Precision::F32);
        assert_eq!(cpu(&b).host - cpu(&a).host, row);
        assert_eq!(gpu(&b).device - gpu(&a).device, row);
        assert_eq!(gpu(&b).host, gpu(&a).host);
    }

    #[test]
    fn mem_available_reads_kilobytes() {
        let text = "MemTotal:       32000000 kB\nMemAvailable:   1000 kB\n";
        assert_eq!(mem_available(text), Some(1_024_000));
        assert_eq!(mem_available("MemTotal: 5 kB\n"), None);
    }
}
