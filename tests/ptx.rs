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

#[test]
fn every_kernel_is_an_entry_of_every_target() {
    assert_eq!(
        ptx::PTX.iter().map(|(cc, _)| *cc).collect::<Vec<_>>(),
        vec![35, 70, 90]
    );
    for (cc, text) in ptx::PTX {
        assert!(
            text.contains(&format!(".target sm_{cc}")),
            "sm_{cc} file has another target"
        );
        for k in Kernel::ALL {
            let entry = format!(".entry {}(", k.symbol());
            assert!(text.contains(&entry), "sm_{cc} PTX lacks {}", k.symbol());
        }
        let entries = text.matches(".entry ").count();
        assert_eq!(
            entries,
            Kernel::ALL.len(),
            "sm_{cc} PTX has entries the registry does not list"
        );
    }
}

#[test]
fn no_unresolved_externals() {
    for (cc, text) in ptx::PTX {
        for line in text.lines().filter(|l| l.contains(".extern")) {
            assert!(
                DEVICE_RUNTIME.iter().any(|f| line.contains(f)),
                "sm_{cc} PTX calls an unresolved function: {line}"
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
