//! A bounded mutation fuzzer over the scene parser and resolver and the
//! mesh readers (the harness is `blaze_host::fuzzing`), run by
//! `cargo test`: seeded by every shipped scene, the regression corpus
//! (tests/corpus) and its meshes, each input mutated byte by byte and by
//! TOML-aware edits (extreme numbers, swapped tables, dropped fields).
//! Every input must give `Ok` or an input error, never a panic; one that
//! panics is written under the target directory and the test fails
//! naming it. `BLAZE_FUZZ_SECONDS` (default 10) bounds the time,
//! `BLAZE_FUZZ_SEED` picks another sequence. See docs/fuzzing.md.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use blaze_host::fuzzing::{self, Outcome};
use blaze_host::scene::SplitMix64;

/// Most inputs one run tries, whatever the time budget.
const MAX_ITERATIONS: u64 = 200_000;
const DEFAULT_SECONDS: f64 = 10.0;

/// Numbers a scene should refuse or survive: zeros, the extremes of f64
/// and f32, non-finite spellings, huge and negative integers.
const EXTREMES: &[&str] = &[
    "0",
    "-0.0",
    "1e-300",
    "1e308",
    "-1e308",
    "1e39",
    "-1e39",
    "nan",
    "inf",
    "-inf",
    "1e20",
    "5e-324",
    "18446744073709551615",
    "4294967296",
    "2147483647",
    "-1",
    "-9223372036854775808",
    "1e-45",
    "3.5e38",
    "0.5",
    "1",
    "100000",
];

/// A seed: a scene (named by its path, so its mesh files resolve) or a
/// mesh file's bytes with its format.
#[derive(Clone)]
enum Seed {
    Scene { file: String, text: String },
    Mesh { ext: String, bytes: Vec<u8> },
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    out.sort();
    out
}

/// Every shipped scene, the corpus's scenes and its meshes.
fn seeds() -> Vec<Seed> {
    let dirs = [
        root().join("scenes"),
        root().join("tests/corpus"),
        root().join("tests/corpus/meshes"),
    ];
    let mut seeds = Vec::new();
    for path in dirs.iter().flat_map(|d| files(d)) {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        match ext.as_str() {
            "toml" => seeds.push(Seed::Scene {
                file: path.display().to_string(),
                text: String::from_utf8_lossy(&bytes).into_owned(),
            }),
            "obj" | "stl" => seeds.push(Seed::Mesh { ext, bytes }),
            _ => {}
        }
    }
    seeds
}

fn pick<'a, T>(rng: &mut SplitMix64, xs: &'a [T]) -> &'a T {
    &xs[(rng.next_u64() % xs.len() as u64) as usize]
}

fn below(rng: &mut SplitMix64, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// The byte ranges of the numbers in `text` (a digit run with its sign,
/// point and exponent).
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            && (i == 0 || !(text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_'));
        if !starts {
            i += 1;
            continue;
        }
        let start = if i > 0 && text[i - 1] == b'-' {
            i - 1
        } else {
            i
        };
        let mut j = i;
        while j < text.len() && (text[j].is_ascii_alphanumeric() || b".+-".contains(&text[j])) {
            j += 1;
        }
        out.push((start, j));
        i = j;
    }
    out
}

/// The lines of `text`, split into tables at each `[` header.
fn tables(text: &str) -> Vec<String> {
    let mut out: Vec<String> = vec![String::new()];
    for line in text.lines() {
        if line.trim_start().starts_with('[') && !line.contains('=') {
            out.push(String::new());
        }
        if let Some(t) = out.last_mut() {
            t.push_str(line);
            t.push('\n');
        }
    }
    out
}

/// One TOML-aware or byte-level edit of `input`; `other` is another seed
/// to splice from.
fn mutate(rng: &mut SplitMix64, input: &mut Vec<u8>, other: &[u8]) {
    let len = input.len();
    match rng.next_u64() % 10 {
        0..=2 => {
            let nums = numbers(input);
            if !nums.is_empty() {
                let (a, b) = *pick(rng, &nums);
                let with = pick(rng, EXTREMES).as_bytes().to_vec();
                input.splice(a..b, with);
            }
        }
        3 => {
            let text = String::from_utf8_lossy(input).into_owned();
            let mut t = tables(&text);
            let (a, b) = (below(rng, t.len()), below(rng, t.len()));
            t.swap(a, b);
            *input = t.concat().into_bytes();
        }
        4 | 5 => {
            // Drop or duplicate a line, or graft one (a field of another
            // seed: a key this table may not have, or hold twice).
            let (text, donor) = (
                String::from_utf8_lossy(input).into_owned(),
                String::from_utf8_lossy(other),
            );
            let mut lines: Vec<&str> = text.lines().collect();
            let fields: Vec<&str> = donor.lines().filter(|l| l.contains('=')).collect();
            if !lines.is_empty() {
                let k = below(rng, lines.len());
                match rng.next_u64() % 3 {
                    0 => drop(lines.remove(k)),
                    1 => lines.insert(k, lines[k]),
                    _ if !fields.is_empty() => lines.insert(k, *pick(rng, &fields)),
                    _ => {}
                }
            }
            *input = (lines.join("\n") + "\n").into_bytes();
        }
        6 if len > 0 => {
            let k = below(rng, len);
            input[k] ^= 1 << (rng.next_u64() % 8);
        }
        7 => {
            let k = below(rng, len + 1);
            input.insert(k, *pick(rng, b"0123456789.-+e[]{},=\"\n #x"));
        }
        8 if len > 0 => {
            let a = below(rng, len);
            let b = (a + 1 + below(rng, 16)).min(len);
            input.drain(a..b);
        }
        _ if !other.is_empty() => {
            let a = below(rng, other.len());
            let b = (a + 1 + below(rng, 64)).min(other.len());
            let at = below(rng, len + 1);
            input.splice(at..at, other[a..b].iter().copied());
        }
        _ => {}
    }
}

fn bytes_of(seed: &Seed) -> &[u8] {
    match seed {
        Seed::Scene { text, .. } => text.as_bytes(),
        Seed::Mesh { bytes, .. } => bytes,
    }
}

/// Runs one input through the harness: a scene's outcome (none for a
/// mesh), or what went wrong.
fn run_one(seed: &Seed, input: &[u8]) -> Result<Option<Outcome>, String> {
    let outcome = catch_unwind(AssertUnwindSafe(|| match seed {
        Seed::Scene { file, .. } => fuzzing::scene(&String::from_utf8_lossy(input), file).map(Some),
        Seed::Mesh { ext, .. } => {
            fuzzing::mesh(input, ext);
            Ok(None)
        }
    }));
    match outcome {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(format!("panicked: {msg}"))
        }
    }
}

/// Keeps a failing input where a developer finds it; returns its path.
fn keep(seed: &Seed, input: &[u8]) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-crashes");
    let _ = std::fs::create_dir_all(&dir);
    let ext = match seed {
        Seed::Scene { .. } => "toml",
        Seed::Mesh { ext, .. } => ext,
    };
    let hash = input.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    let path = dir.join(format!("crash-{hash:016x}.{ext}"));
    let _ = std::fs::write(&path, input);
    path
}

fn budget() -> Duration {
    let secs = std::env::var("BLAZE_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(DEFAULT_SECONDS);
    Duration::from_secs_f64(secs)
}

#[test]
fn mutated_inputs_give_ok_or_an_input_error() {
    let seeds = seeds();
    assert!(seeds.len() >= 12, "only {} seeds found", seeds.len());
    // The panic hook would print every caught panic; the test reports them.
    std::panic::set_hook(Box::new(|_| {}));
    let base: u64 = std::env::var("BLAZE_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(26);
    let (start, budget) = (Instant::now(), budget());
    let mut failures = Vec::new();
    let mut tried = 0u64;
    // Scenes accepted, refused as TOML, refused for a value.
    let mut tally = [0u64; 3];
    while tried < MAX_ITERATIONS && start.elapsed() < budget && failures.len() < 10 {
        let mut rng = SplitMix64(base ^ tried.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let seed = pick(&mut rng, &seeds).clone();
        let other = pick(&mut rng, &seeds).clone();
        let mut input = bytes_of(&seed).to_vec();
        for _ in 0..1 + below(&mut rng, 4) {
            mutate(&mut rng, &mut input, bytes_of(&other));
        }
        match run_one(&seed, &input) {
            Ok(Some(o)) => tally[o as usize] += 1,
            Ok(None) => {}
            Err(why) => failures.push(format!("{}: {why}", keep(&seed, &input).display())),
        }
        tried += 1;
    }
    let _ = std::panic::take_hook();
    let [accepted, syntax, value] = tally;
    eprintln!(
        "fuzz: {tried} inputs in {:.1} s; scenes: {accepted} accepted, {syntax} refused as TOML, \
         {value} refused for a value",
        start.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} failing inputs:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The mutations must reach the resolver, not stop at the TOML parser.
    if tried >= 200 {
        assert!(
            accepted > 0 && value > 0,
            "scenes: {tally:?}: the mutations are too weak"
        );
    }
}

/// Every input the fuzzer once failed on (tests/corpus) still gives `Ok`
/// or an input error.
#[test]
fn the_regression_corpus_is_refused_cleanly() {
    let seeds = seeds();
    for seed in &seeds {
        if let Err(why) = run_one(seed, bytes_of(seed)) {
            let name = match seed {
                Seed::Scene { file, .. } => file.clone(),
                Seed::Mesh { ext, .. } => format!("a .{ext} mesh"),
            };
            panic!("{name}: {why}");
        }
    }
}
