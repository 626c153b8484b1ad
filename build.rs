//! Compiles the kernels crate to PTX with rustc's own nvptx64-nvidia-cuda
//! backend, one file per target architecture, for the binary to embed.
//!
//! Toolchain, in order: `BLAZE_PTX_RUSTC` (with `BLAZE_PTX_CARGO` beside it);
//! Debian's rustc-web (/usr/bin/rustc with /usr/lib/rustlib/src); a rustup
//! nightly with rust-src. `scripts/install-ptx-toolchain.sh` installs the
//! Debian one. Without any, or with `BLAZE_PTX=committed`, the PTX committed
//! in `kernels/ptx/` is used and a cargo warning says so, so a user with only
//! stable Rust still gets the GPU backend.
//!
//! `BLAZE_PTX_CHECK=1` fails the build if the fresh PTX differs from the
//! committed files (CI); `BLAZE_PTX_UPDATE=1` rewrites them.

use std::path::{Path, PathBuf};
use std::process::Command;

/// (name, compute capability x 10). sm_35 is Kepler, the oldest target with
/// dynamic parallelism; sm_70 serves Volta to Ada; sm_90 is Hopper.
const TARGETS: [(&str, u32); 3] = [("sm_35", 35), ("sm_70", 70), ("sm_90", 90)];

/// (file stem, kernels-crate feature, table name). The dynamic-parallelism
/// module calls the device runtime, so it loads only once linked with
/// libcudadevrt.a; the plain one loads anywhere.
const VARIANTS: [(&str, Option<&str>, &str); 2] = [
    ("blaze_kernels", None, "PTX"),
    ("blaze_kernels_dynamic", Some("dynamic"), "PTX_DYNAMIC"),
];

struct Toolchain {
    rustc: PathBuf,
    cargo: PathBuf,
    extra_path: Vec<PathBuf>,
    label: String,
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    for p in [
        "kernels/src",
        "kernels/Cargo.toml",
        "kernels/ptx",
        "Cargo.lock",
        "build.rs",
    ] {
        println!("cargo:rerun-if-changed={p}");
    }
    for v in [
        "BLAZE_PTX",
        "BLAZE_PTX_RUSTC",
        "BLAZE_PTX_CARGO",
        "BLAZE_PTX_CHECK",
        "BLAZE_PTX_UPDATE",
        "BLAZE_LLVM_BITCODE_LINKER",
    ] {
        println!("cargo:rerun-if-env-changed={v}");
    }
    let committed = root.join("kernels/ptx");
    let check = std::env::var("BLAZE_PTX_CHECK").is_ok_and(|v| v == "1");
    let update = std::env::var("BLAZE_PTX_UPDATE").is_ok_and(|v| v == "1");
    let forced = std::env::var("BLAZE_PTX").is_ok_and(|v| v == "committed");
    let toolchain = if forced { None } else { find_toolchain() };

    let source: String;
    match toolchain {
        Some(tc) => {
            source = tc.label.clone();
            for ((name, _), (stem, feature, _)) in TARGETS
                .iter()
                .flat_map(|t| VARIANTS.iter().map(move |v| (t, v)))
            {
                let fresh = build_ptx(&tc, &root, &out, name, *feature);
                let file = format!("{stem}.{name}.ptx");
                let old = std::fs::read_to_string(committed.join(&file)).unwrap_or_default();
                if check && old != fresh {
                    panic!(
                        "kernels/ptx/{file} is stale: the kernels compile to different PTX. \
                         Regenerate with `BLAZE_PTX_UPDATE=1 cargo build --release` and commit it"
                    );
                }
                if update && old != fresh {
                    std::fs::create_dir_all(&committed).expect("create kernels/ptx");
                    std::fs::write(committed.join(&file), &fresh).expect("write committed PTX");
                }
                std::fs::write(out.join(&file), fresh).expect("write PTX to OUT_DIR");
            }
        }
        None => {
            if check {
                panic!("BLAZE_PTX_CHECK=1 but no PTX toolchain was found (run scripts/install-ptx-toolchain.sh)");
            }
            // The committed PTX is the normal path for a user with stable
            // Rust alone, so it is no warning; `blaze info` names the source.
            source = if forced {
                "committed (BLAZE_PTX=committed)".into()
            } else {
                "committed (no PTX toolchain found; scripts/install-ptx-toolchain.sh installs one)"
                    .into()
            };
            for ((name, _), (stem, _, _)) in TARGETS
                .iter()
                .flat_map(|t| VARIANTS.iter().map(move |v| (t, v)))
            {
                let file = format!("{stem}.{name}.ptx");
                let text = std::fs::read_to_string(committed.join(&file)).unwrap_or_else(|e| {
                    panic!("kernels/ptx/{file} is missing ({e}) and no PTX toolchain was found")
                });
                std::fs::write(out.join(&file), text).expect("write PTX to OUT_DIR");
            }
        }
    }

    let mut table = String::new();
    for (stem, _, var) in VARIANTS {
        table.push_str(&format!(
            "/// Embedded PTX of {stem}, oldest target first: (compute capability x 10, text).\n"
        ));
        table.push_str(&format!("pub static {var}: &[(u32, &str)] = &[\n"));
        for (name, cc) in TARGETS {
            table.push_str(&format!(
                "    ({cc}, include_str!(concat!(env!(\"OUT_DIR\"), \"/{stem}.{name}.ptx\"))),\n"
            ));
        }
        table.push_str("];\n");
    }
    table.push_str(&format!(
        "/// Where the embedded PTX came from.\npub const PTX_SOURCE: &str = {source:?};\n"
    ));
    std::fs::write(out.join("ptx_table.rs"), table).expect("write ptx_table.rs");
}

fn find_toolchain() -> Option<Toolchain> {
    let linker_dirs = linker_dirs();
    if let Ok(rustc) = std::env::var("BLAZE_PTX_RUSTC") {
        let rustc = PathBuf::from(rustc);
        let cargo = std::env::var("BLAZE_PTX_CARGO")
            .map(PathBuf::from)
            .unwrap_or_else(|_| rustc.with_file_name("cargo"));
        return Some(Toolchain {
            label: format!("BLAZE_PTX_RUSTC={}", rustc.display()),
            rustc,
            cargo,
            extra_path: linker_dirs,
        });
    }
    let debian = Path::new("/usr/bin/rustc");
    if debian.exists()
        && Path::new("/usr/bin/cargo").exists()
        && Path::new("/usr/lib/rustlib/src/rust/library").exists()
        && has_nvptx_target(debian)
        && linker_found(&linker_dirs)
    {
        return Some(Toolchain {
            rustc: debian.to_path_buf(),
            cargo: PathBuf::from("/usr/bin/cargo"),
            extra_path: linker_dirs,
            label: "system rustc".into(),
        });
    }
    // A rustup nightly with rust-src and the llvm-bitcode-linker component.
    let which = |tool: &str| -> Option<PathBuf> {
        let o = Command::new("rustup")
            .args(["which", "--toolchain", "nightly", tool])
            .output()
            .ok()?;
        o.status
            .success()
            .then(|| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()))
    };
    let (rustc, cargo) = (which("rustc")?, which("cargo")?);
    let sysroot = Command::new(&rustc)
        .args(["--print", "sysroot"])
        .output()
        .ok()?;
    let sysroot = PathBuf::from(String::from_utf8_lossy(&sysroot.stdout).trim());
    if !sysroot.join("lib/rustlib/src/rust/library").exists() || !has_nvptx_target(&rustc) {
        return None;
    }
    Some(Toolchain {
        rustc,
        cargo,
        extra_path: linker_dirs,
        label: "rustup nightly".into(),
    })
}

/// Directories put in front of PATH for the nested build: where
/// llvm-bitcode-linker is, and LLVM 22's llvm-link/opt/llc, which must come
/// before any older LLVM on PATH.
fn linker_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(d) = std::env::var("BLAZE_LLVM_BITCODE_LINKER") {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("/opt/blaze-ptx/release"));
    dirs.push(PathBuf::from("/usr/lib/llvm-22/bin"));
    dirs
}

fn linker_found(dirs: &[PathBuf]) -> bool {
    let path: Vec<PathBuf> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect())
        .unwrap_or_default();
    dirs.iter()
        .chain(path.iter())
        .any(|d| d.join("llvm-bitcode-linker").exists())
}

fn has_nvptx_target(rustc: &Path) -> bool {
    Command::new(rustc)
        .args(["--print", "target-list"])
        .output()
        .is_ok_and(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .any(|l| l == "nvptx64-nvidia-cuda")
        })
}

fn build_ptx(
    tc: &Toolchain,
    root: &Path,
    out: &Path,
    target_cpu: &str,
    feature: Option<&str>,
) -> String {
    // Both variants share a target directory: core is built once per target.
    let target_dir = out.join("ptx-build").join(target_cpu);
    let mut cmd = Command::new(&tc.cargo);
    // The outer build's cargo and rustc settings must not leak in.
    for (k, _) in std::env::vars_os() {
        let k = k.to_string_lossy().into_owned();
        if (k.starts_with("CARGO") && k != "CARGO_HOME")
            || (k.starts_with("RUST") && !k.starts_with("RUSTUP"))
            || k == "OUT_DIR"
            || k == "TARGET"
            || k == "HOST"
        {
            cmd.env_remove(&k);
        }
    }
    let path = std::env::join_paths(
        tc.extra_path.iter().cloned().chain(
            std::env::var_os("PATH")
                .map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
                .unwrap_or_default(),
        ),
    )
    .expect("PATH");
    cmd.current_dir(root.join("kernels"))
        .env("PATH", path)
        .env("RUSTC", &tc.rustc)
        .env("RUSTC_BOOTSTRAP", "1")
        .env("RUSTFLAGS", format!("-C target-cpu={target_cpu}"))
        .env("CARGO_PROFILE_RELEASE_DEBUG", "false")
        .env("CARGO_PROFILE_RELEASE_PANIC", "abort")
        .args([
            "build",
            "--release",
            "--locked",
            "--target",
            "nvptx64-nvidia-cuda",
            "-Zbuild-std=core",
            "--target-dir",
        ])
        .arg(&target_dir);
    if let Some(f) = feature {
        cmd.args(["--features", f]);
    }
    let status = cmd
        .status()
        .unwrap_or_else(|e| panic!("cannot run {} for the PTX build: {e}", tc.cargo.display()));
    if !status.success() {
        panic!(
            "the kernels failed to compile to PTX for {target_cpu} with {} ({}). \
             Set BLAZE_PTX=committed to use the committed PTX instead",
            tc.label,
            tc.rustc.display()
        );
    }
    let ptx = target_dir.join("nvptx64-nvidia-cuda/release/blaze_kernels.ptx");
    std::fs::read_to_string(&ptx).unwrap_or_else(|e| panic!("cannot read {}: {e}", ptx.display()))
}
