//! The embedded PTX: every registered kernel is an entry point of every
//! target, and nothing calls an unresolved function but the CUDA device
//! runtime's.

use blaze_host::backend::cuda::{select_ptx, with_launch_bounds};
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

/// The header of `k`'s entry in `text`: from `.entry` to its body's `{`.
fn entry_header<'a>(text: &'a str, k: &Kernel) -> &'a str {
    let entry = format!(".entry {k}(");
    let start = text.find(&entry).expect("the entry is in the PTX");
    let open = text[start..].find('{').expect("the entry has a body");
    &text[start..start + open]
}

/// Each bounded kernel gets its bounds between its parameter list and its
/// body, every other entry is left as it was, and nothing else changes.
#[test]
fn launch_bounds_sit_between_each_bounded_entrys_parameters_and_body() {
    let bounded: Vec<Kernel> = Kernel::all(true)
        .filter(|k| k.min_blocks().is_some())
        .collect();
    assert!(!bounded.is_empty(), "no kernel has launch bounds");
    for (dynamic, table) in [(false, ptx::PTX), (true, ptx::PTX_DYNAMIC)] {
        for (cc, text) in table {
            let out = with_launch_bounds(text, dynamic).expect("bounds written");
            for k in Kernel::all(dynamic) {
                let header = entry_header(&out, &k);
                match k.min_blocks() {
                    Some(b) => {
                        let (params, bounds) = header.rsplit_once(")").expect("a parameter list");
                        let want = format!(".maxntid 256, 1, 1\n.minnctapersm {b}\n");
                        assert!(
                            bounds.ends_with(&want) && !params.contains(".maxntid"),
                            "sm_{cc} {k}: bounds not after the parameters: {header}"
                        );
                    }
                    None => assert!(
                        !header.contains(".minnctapersm"),
                        "sm_{cc} {k} is bounded but should not be"
                    ),
                }
            }
            let unbounded = out
                .lines()
                .filter(|l| !l.starts_with(".maxntid ") && !l.starts_with(".minnctapersm "))
                .collect::<Vec<_>>();
            assert_eq!(
                unbounded,
                text.lines().collect::<Vec<_>>(),
                "sm_{cc}: more than the bounds changed"
            );
        }
    }
}

/// On the GPU the JIT keeps the bounds: the sphere pair pass, with and
/// without friction, fits the blocks its bounds ask for.
#[test]
#[ignore = "needs a CUDA GPU"]
fn the_sphere_pass_fits_its_bounds_on_the_gpu() {
    use blaze_host::backend::cuda::{register_ptx, CudaBackend, Layout};
    use blaze_host::tools::bench::{
        ablation_model, bench_model, bench_model_onset, BenchLaw, BenchShape, Packing,
    };
    register_ptx(ptx::PTX, ptx::PTX_DYNAMIC);
    let (sphere, loose, viscous) = (BenchShape::Sphere, Packing::Loose, BenchLaw::Viscous);
    for model in [
        bench_model(1000),
        ablation_model(1000),
        bench_model_onset(1000, sphere, loose, viscous, 0.0, true),
    ] {
        let model = model.expect("bench scene");
        let b = CudaBackend::new(&model, Layout::Sorted).expect("backend");
        let (k, regs, blocks) = b.occupancy(Family::Contacts).expect("occupancy");
        let want = k.min_blocks().expect("the sphere pass is bounded");
        eprintln!("{k}: {regs} registers, {blocks} blocks of 256 a multiprocessor");
        assert!(
            blocks >= want,
            "{k}: {blocks} blocks fit, its bounds ask {want}"
        );
    }
}
