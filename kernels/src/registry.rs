//! The one list of GPU entry points. A kernel is a [`Family`] (one argument
//! block, one body) compiled once per combination of the physics [`Flags`]
//! the family varies over; its PTX symbol is the family's base name with
//! `_flag` for each flag set, in [`Flags::NAMES`] order (`blaze_world_friction_poly`).
//! `gpu.rs` defines the variants from the same flag list, the CUDA backend
//! loads them by [`Kernel`], the CPU backend turns the same [`Flags`] into
//! const generics with [`with_flags!`](crate::with_flags), and a test checks that every
//! variant is in every embedded PTX file.

use core::fmt;

/// Physics switches that select a compiled variant: a scene compiles in no
/// more than it uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Flags(pub u8);

impl Flags {
    pub const NONE: Flags = Flags(0);
    /// Tangential forces (some contact has mu > 0).
    pub const FRICTION: Flags = Flags(1);
    /// Quadratic air drag.
    pub const DRAG: Flags = Flags(1 << 1);
    /// Some particle type is a polyhedron: orientations and shape tables.
    pub const POLY: Flags = Flags(1 << 2);
    /// Angular velocity and orientation evolve.
    pub const ROTATION: Flags = Flags(1 << 3);
    /// Some contact law has a tangential spring: the contact store.
    pub const HISTORY: Flags = Flags(1 << 4);
    /// Contacts begin and end at steps (`contact_onset = "at_step"`): the
    /// near contacts' window is compiled out. Spheres only: passes with
    /// polyhedra read the onset at run time ([`Kernel::of`]).
    pub const AT_STEP: Flags = Flags(1 << 5);

    /// Each flag with its symbol suffix, in the order suffixes are written.
    pub const NAMES: [(Flags, &'static str); 6] = [
        (Flags::FRICTION, "friction"),
        (Flags::DRAG, "drag"),
        (Flags::POLY, "poly"),
        (Flags::ROTATION, "rotation"),
        (Flags::HISTORY, "history"),
        (Flags::AT_STEP, "at_step"),
    ];

    pub const fn contains(self, f: Flags) -> bool {
        self.0 & f.0 == f.0
    }

    pub const fn union(self, f: Flags) -> Flags {
        Flags(self.0 | f.0)
    }

    pub const fn intersect(self, f: Flags) -> Flags {
        Flags(self.0 & f.0)
    }

    pub const fn without(self, f: Flags) -> Flags {
        Flags(self.0 & !f.0)
    }

    /// Every subset of `self`, `self` itself first.
    pub fn subsets(self) -> impl Iterator<Item = Flags> {
        let all = self.0;
        let mut next = Some(all);
        core::iter::from_fn(move || {
            let s = next?;
            next = (s != 0).then(|| (s - 1) & all);
            Some(Flags(s))
        })
    }
}

/// A kernel family: one entry body over one argument block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Family {
    Drift,
    Discharge,
    HashCount,
    ScanReduce,
    ScanApply,
    ScanSerial,
    Scatter,
    SortCells,
    Gather,
    /// The flat contact pass over the sorted state.
    Contacts,
    /// The paper's unsorted-state ablation (frictionless spheres).
    ContactsUnsorted,
    /// The paper's array-of-structures ablation (frictionless spheres).
    ContactsAos,
    PackAos,
    World,
    Kick,
    StatsPartials,
    /// The live view's quantized frame.
    Frame,
    SplitRows,
    SplitPairs,
    DynGather,
    /// Only in the dynamic-parallelism module.
    DynParent,
    /// Only in the dynamic-parallelism module.
    DynChild,
}

impl Family {
    pub const ALL: [Family; 22] = [
        Family::Drift,
        Family::Discharge,
        Family::HashCount,
        Family::ScanReduce,
        Family::ScanApply,
        Family::ScanSerial,
        Family::Scatter,
        Family::SortCells,
        Family::Gather,
        Family::Contacts,
        Family::ContactsUnsorted,
        Family::ContactsAos,
        Family::PackAos,
        Family::World,
        Family::Kick,
        Family::StatsPartials,
        Family::Frame,
        Family::SplitRows,
        Family::SplitPairs,
        Family::DynGather,
        Family::DynParent,
        Family::DynChild,
    ];

    /// The PTX symbol of the variant with no flag set.
    pub const fn base(self) -> &'static str {
        match self {
            Family::Drift => "blaze_drift",
            Family::Discharge => "blaze_discharge",
            Family::HashCount => "blaze_hash_count",
            Family::ScanReduce => "blaze_scan_reduce",
            Family::ScanApply => "blaze_scan_apply",
            Family::ScanSerial => "blaze_scan_serial",
            Family::Scatter => "blaze_scatter",
            Family::SortCells => "blaze_sort_cells",
            Family::Gather => "blaze_gather",
            Family::Contacts => "blaze_contacts",
            Family::ContactsUnsorted => "blaze_contacts_unsorted",
            Family::ContactsAos => "blaze_contacts_aos",
            Family::PackAos => "blaze_pack_aos",
            Family::World => "blaze_world",
            Family::Kick => "blaze_kick",
            Family::StatsPartials => "blaze_stats_partials",
            Family::Frame => "blaze_frame",
            Family::SplitRows => "blaze_contacts_split_rows",
            Family::SplitPairs => "blaze_contacts_split_pairs",
            Family::DynGather => "blaze_contacts_dyn_gather",
            Family::DynParent => "blaze_contacts_dyn_parent",
            Family::DynChild => "blaze_contacts_dyn_child",
        }
    }

    /// The flags the family is compiled over.
    pub const fn varies(self) -> Flags {
        match self {
            Family::Contacts => Flags::FRICTION
                .union(Flags::POLY)
                .union(Flags::HISTORY)
                .union(Flags::AT_STEP),
            Family::World => Flags::FRICTION
                .union(Flags::DRAG)
                .union(Flags::POLY)
                .union(Flags::HISTORY)
                .union(Flags::AT_STEP),
            // The paper's ablations, of frictionless spheres.
            Family::ContactsUnsorted | Family::ContactsAos => Flags::AT_STEP,
            // Without polyhedra the inertia is isotropic and needs no frame.
            Family::Kick => Flags::POLY.union(Flags::ROTATION),
            Family::SplitRows
            | Family::SplitPairs
            | Family::DynGather
            | Family::DynParent
            | Family::DynChild => Flags::FRICTION,
            _ => Flags::NONE,
        }
    }

    /// In the dynamic-parallelism module only (which has the rest too).
    pub const fn dynamic_only(self) -> bool {
        matches!(self, Family::DynParent | Family::DynChild)
    }
}

/// Threads per block of the launches that give each particle a thread.
pub const BLOCK: u32 = 256;

/// A GPU entry point: a family compiled for some flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Kernel {
    pub family: Family,
    /// Only flags the family varies over.
    pub flags: Flags,
}

impl Kernel {
    /// The variant of `family` that a scene with `flags` runs. A pass with
    /// polyhedra is compiled with the window and takes a scene's
    /// `"at_step"` from its inputs' `window_dt` (0), which gives the same
    /// forces: compiling the window out is worth it in the sphere passes,
    /// not in passes as heavy as the polyhedra's, twice.
    pub const fn of(family: Family, flags: Flags) -> Kernel {
        let f = flags.intersect(family.varies());
        Kernel {
            family,
            flags: if f.contains(Flags::POLY) {
                f.without(Flags::AT_STEP)
            } else {
                f
            },
        }
    }

    /// The blocks of [`BLOCK`] threads the variant is compiled to keep
    /// on one multiprocessor at once (PTX `.minnctapersm`, what CUDA C's
    /// `__launch_bounds__` writes), which caps its registers; `None`
    /// leaves them to the JIT. The sphere pair pass spends its time
    /// waiting on its partners' reads, so it runs as fast as the warps it
    /// keeps in flight: the near contacts' window cost it a block of
    /// occupancy, and these bounds give back the blocks it had before
    /// (bench/RESULTS.md, "the sphere pass's occupancy").
    pub const fn min_blocks(self) -> Option<u32> {
        let f = self.flags;
        match self.family {
            Family::Contacts if f.contains(Flags::POLY) || f.contains(Flags::HISTORY) => None,
            Family::Contacts if f.contains(Flags::FRICTION) => Some(3),
            Family::Contacts => Some(4),
            _ => None,
        }
    }

    /// Every variant of every family, or of those in the plain module.
    pub fn all(dynamic: bool) -> impl Iterator<Item = Kernel> {
        Family::ALL
            .into_iter()
            .filter(move |f| dynamic || !f.dynamic_only())
            .flat_map(|f| {
                f.varies()
                    .subsets()
                    .filter(|s| !(s.contains(Flags::POLY) && s.contains(Flags::AT_STEP)))
                    .map(move |s| Kernel::of(f, s))
            })
    }
}

/// The PTX symbol.
impl fmt::Display for Kernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.family.base())?;
        for (flag, name) in Flags::NAMES {
            if self.flags.contains(flag) {
                write!(f, "_{name}")?;
            }
        }
        Ok(())
    }
}

/// Evaluates `$body` with each named flag of `$flags` bound to a `const`
/// boolean of the same name, so a runtime [`Flags`] value picks the const
/// generic instance: `with_flags!(flags; FRICTION, POLY => pass::<FRICTION, POLY>())`.
/// The names are [`Flags`]' associated constants.
#[macro_export]
macro_rules! with_flags {
    ($flags:expr; => $body:expr) => {
        $body
    };
    ($flags:expr; $name:ident $(, $rest:ident)* => $body:expr) => {
        if $flags.contains($crate::registry::Flags::$name) {
            const $name: bool = true;
            $crate::with_flags!($flags; $($rest),* => $body)
        } else {
            const $name: bool = false;
            $crate::with_flags!($flags; $($rest),* => $body)
        }
    };
}
