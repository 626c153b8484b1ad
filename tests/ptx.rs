//! The embedded PTX: every registered kernel is an entry point of every
//! target, and nothing calls an unresolved function but the CUDA device
//! runtime's.

use blaze_host::backend::cuda::select_ptx;
use blaze_kernels::registry::Kernel;

#[allow(dead_code)]
mod ptx {
    include!(concat!(env!("OUT_DIR"), "/ptx_table.rs"));
}

/// Device-runtime functions that PTX may leave external (linked with
/// libcudadevrt.a for dynamic parallelism).
const DEVICE_RUNTIME: [&str; 4] = [
    "cudaGetParameterBufferV2",
    "cudaLaunchDeviceV2",
    "__cudaCDP2GetParameterBufferV2",
    "__cudaCDP2LaunchDeviceV2",
];

/// The plain module holds exactly the registry's kernels; the dynamic one
/// those and the dynamic narrow phase's.
#[test]
fn every_kernel_is_an_entry_of_every_target() {
    let modules: [(&str, &[(u32, &str)], Vec<Kernel>); 2] = [
        ("plain", ptx::PTX, Kernel::ALL.to_vec()),
        (
            "dynamic",
            ptx::PTX_DYNAMIC,
            Kernel::ALL
                .iter()
                .chain(&Kernel::DYNAMIC)
                .copied()
                .collect(),
        ),
    ];
    for (module, table, kernels) in modules {
        assert_eq!(
            table.iter().map(|(cc, _)| *cc).collect::<Vec<_>>(),
            vec![35, 70, 90]
        );
        for (cc, text) in table {
            assert!(
                text.contains(&format!(".target sm_{cc}")),
                "{module} sm_{cc} file has another target"
            );
            for k in &kernels {
                let entry = format!(".entry {}(", k.symbol());
                assert!(
                    text.contains(&entry),
                    "{module} sm_{cc} PTX lacks {}",
                    k.symbol()
                );
            }
            let entries = text.matches(".entry ").count();
            assert_eq!(
                entries,
                kernels.len(),
                "{module} sm_{cc} PTX has entries the registry does not list"
            );
        }
    }
}

/// The plain module loads without the device runtime: it calls nothing
/// external. The dynamic one calls the device runtime and nothing else.
#[test]
fn no_unresolved_externals() {
    for (cc, text) in ptx::PTX {
        let ext: Vec<_> = text.lines().filter(|l| l.contains(".extern")).collect();
        assert!(
            ext.is_empty(),
            "plain sm_{cc} PTX calls external functions: {ext:?}"
        );
    }
    for (cc, text) in ptx::PTX_DYNAMIC {
        let ext: Vec<_> = text.lines().filter(|l| l.contains(".extern")).collect();
        assert!(!ext.is_empty(), "dynamic sm_{cc} PTX launches nothing");
        for line in ext {
            assert!(
                DEVICE_RUNTIME.iter().any(|f| line.contains(f)),
                "dynamic sm_{cc} PTX calls an unresolved function: {line}"
            );
        }
    }
}

#[test]
fn the_newest_target_not_above_the_device_is_chosen() {
    assert_eq!(select_ptx(ptx::PTX, 90).map(|p| p.0), Some(90));
    assert_eq!(select_ptx(ptx::PTX, 89).map(|p| p.0), Some(70));
    assert_eq!(select_ptx(ptx::PTX, 75).map(|p| p.0), Some(70));
    assert_eq!(select_ptx(ptx::PTX, 61).map(|p| p.0), Some(35));
    assert_eq!(select_ptx(ptx::PTX, 30), None);
}
