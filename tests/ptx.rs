//! The embedded PTX: every registered kernel is an entry point of every
//! target, and nothing calls an unresolved function but the CUDA device
//! runtime's.

use blaze_host::backend::cuda::select_ptx;
use std::collections::HashSet;

use blaze_kernels::registry::{Family, Flags, Kernel};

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
    type Module<'a> = (&'a str, &'a [(u32, &'a str)], Vec<Kernel>);
    let modules: [Module; 2] = [
        ("plain", ptx::PTX, Kernel::all(false).collect()),
        ("dynamic", ptx::PTX_DYNAMIC, Kernel::all(true).collect()),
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
                let entry = format!(".entry {k}(");
                assert!(text.contains(&entry), "{module} sm_{cc} PTX lacks {k}");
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

/// Every variant a scene's flags can select, through the one dispatch
/// both backends use, is a registered kernel, and every registered variant
/// is one some flags select: nothing is compiled that no scene can run.
#[test]
fn every_flag_combination_selects_a_registered_kernel() {
    let registered: HashSet<Kernel> = Kernel::all(true).collect();
    let mut selected = HashSet::new();
    let every = Flags::NAMES
        .iter()
        .fold(Flags::NONE, |a, (f, _)| a.union(*f));
    for flags in every.subsets() {
        for family in Family::ALL {
            let k = Kernel::of(family, flags);
            assert!(
                registered.contains(&k),
                "{k} (flags {flags:?}) is not registered"
            );
            selected.insert(k);
        }
    }
    assert_eq!(selected, registered);
}

/// The names compose from the flags, in one order.
#[test]
fn kernel_names_compose_from_their_flags() {
    let k = Kernel::of(
        Family::World,
        Flags::POLY.union(Flags::FRICTION).union(Flags::ROTATION),
    );
    assert_eq!(k.to_string(), "blaze_world_friction_poly");
    assert_eq!(
        Kernel::of(Family::Drift, Flags::FRICTION).to_string(),
        "blaze_drift"
    );
    let names: HashSet<String> = Kernel::all(true).map(|k| k.to_string()).collect();
    assert_eq!(
        names.len(),
        Kernel::all(true).count(),
        "two variants share a symbol"
    );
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
