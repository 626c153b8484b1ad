//! The fuzz harness, shared by the bounded mutation fuzzer that CI runs
//! (`tests/fuzz.rs`) and the `cargo fuzz` target (`fuzz/`): one input
//! through the scene parser and resolver, or through the mesh readers, as
//! `blaze check` takes it. Every input must end in `Ok` or an input error;
//! anything else (another error, or a panic the caller catches) is a bug.
//! See docs/fuzzing.md.

use crate::engine::sim::{Device, Precision};
use crate::scene::{meshio, parse_scene, LoadOptions};

/// Host memory the harness lets a scene take (64 MB): larger ones are
/// refused by the memory estimate before anything is allocated, as a real
/// run's would be on a smaller machine, so the fuzzer stays fast.
pub const MEMORY_LIMIT: u64 = 64_000_000;

/// How a scene input ended, for the fuzzer's tally.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Resolved and passed every check.
    Accepted,
    /// Refused as TOML (syntax, unknown field, wrong type).
    Syntax,
    /// Refused for a value.
    Value,
}

/// Runs scene `text` (named `file`, which relative mesh paths start from)
/// through resolution and `blaze check`'s further checks. `Err` names a
/// failure that is not an input error.
pub fn scene(text: &str, file: &str) -> Result<Outcome, String> {
    crate::engine::memory::set_limit(MEMORY_LIMIT);
    let opts = LoadOptions::default();
    let checked = parse_scene(text, file, &opts).and_then(|model| {
        crate::scene::derived::check_run(&model, Device::Cpu, Precision::F32)?;
        crate::engine::sim::check_initial_overlaps(&model)
    });
    match checked {
        Ok(()) => Ok(Outcome::Accepted),
        Err(crate::Error::SceneSyntax { .. }) => Ok(Outcome::Syntax),
        Err(e) if e.is_input_error() => Ok(Outcome::Value),
        Err(e) => Err(format!("not an input error: {e}")),
    }
}

/// Runs mesh bytes in format `ext` ("obj" or "stl") through both readers
/// and the convex hull a mesh shape takes. Their errors are messages, so
/// only a panic is a failure.
pub fn mesh(bytes: &[u8], ext: &str) {
    if let Ok(points) = meshio::points_from_bytes(bytes, ext) {
        let _ = crate::scene::shapes::ConvexHull::from_points(&points)
            .map(|h| h.to_principal_frame_with_rotation());
    }
    let _ = meshio::triangles_from_bytes(bytes, ext);
}

/// One fuzz input as `cargo fuzz` gives it: the first byte picks a scene,
/// an OBJ or an STL, the rest is the file.
pub fn any(data: &[u8]) -> Result<(), String> {
    match data.split_first() {
        Some((k, rest)) if k % 3 == 0 => mesh(rest, "obj"),
        Some((k, rest)) if k % 3 == 1 => mesh(rest, "stl"),
        Some((_, rest)) => {
            if let Ok(text) = std::str::from_utf8(rest) {
                return scene(text, "fuzz.toml").map(|_| ());
            }
        }
        None => {}
    }
    Ok(())
}
