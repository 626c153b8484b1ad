//! The one list of GPU entry points. `gpu.rs` defines each symbol, the CUDA
//! backend loads them by [`Kernel`], and a test checks that every symbol is
//! in every embedded PTX file: no kernel name is spelled anywhere else.

/// A GPU entry point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    Drift,
    HashCount,
    ScanReduce,
    ScanApply,
    ScanSerial,
    Scatter,
    SortCells,
    Gather,
    ContactsSoa,
    ContactsSoaFriction,
    ContactsUnsorted,
    ContactsAos,
    World,
    WorldFriction,
    WorldDrag,
    WorldFrictionDrag,
    Kick,
    KickRotation,
    StatsPartials,
    PackAos,
    ContactsPoly,
    ContactsPolyFriction,
    WorldPoly,
    WorldPolyFriction,
    WorldPolyDrag,
    WorldPolyFrictionDrag,
    KickGeneral,
    Discharge,
    ContactsDynParent,
    ContactsDynParentFriction,
    ContactsDynChild,
    ContactsDynChildFriction,
    ContactsDynGather,
}

impl Kernel {
    pub const ALL: [Kernel; 28] = [
        Kernel::Drift,
        Kernel::HashCount,
        Kernel::ScanReduce,
        Kernel::ScanApply,
        Kernel::ScanSerial,
        Kernel::Scatter,
        Kernel::SortCells,
        Kernel::Gather,
        Kernel::ContactsSoa,
        Kernel::ContactsSoaFriction,
        Kernel::ContactsUnsorted,
        Kernel::ContactsAos,
        Kernel::World,
        Kernel::WorldFriction,
        Kernel::WorldDrag,
        Kernel::WorldFrictionDrag,
        Kernel::Kick,
        Kernel::KickRotation,
        Kernel::StatsPartials,
        Kernel::PackAos,
        Kernel::ContactsPoly,
        Kernel::ContactsPolyFriction,
        Kernel::WorldPoly,
        Kernel::WorldPolyFriction,
        Kernel::WorldPolyDrag,
        Kernel::WorldPolyFrictionDrag,
        Kernel::KickGeneral,
        Kernel::Discharge,
    ];

    /// The dynamic-parallelism narrow phase's entry points: only in the
    /// dynamic module (which has [`Kernel::ALL`] too).
    pub const DYNAMIC: [Kernel; 5] = [
        Kernel::ContactsDynParent,
        Kernel::ContactsDynParentFriction,
        Kernel::ContactsDynChild,
        Kernel::ContactsDynChildFriction,
        Kernel::ContactsDynGather,
    ];

    /// The PTX symbol.
    pub const fn symbol(self) -> &'static str {
        match self {
            Kernel::Drift => "blaze_drift",
            Kernel::HashCount => "blaze_hash_count",
            Kernel::ScanReduce => "blaze_scan_reduce",
            Kernel::ScanApply => "blaze_scan_apply",
            Kernel::ScanSerial => "blaze_scan_serial",
            Kernel::Scatter => "blaze_scatter",
            Kernel::SortCells => "blaze_sort_cells",
            Kernel::Gather => "blaze_gather",
            Kernel::ContactsSoa => "blaze_contacts",
            Kernel::ContactsSoaFriction => "blaze_contacts_friction",
            Kernel::ContactsUnsorted => "blaze_contacts_unsorted",
            Kernel::ContactsAos => "blaze_contacts_aos",
            Kernel::World => "blaze_world",
            Kernel::WorldFriction => "blaze_world_friction",
            Kernel::WorldDrag => "blaze_world_drag",
            Kernel::WorldFrictionDrag => "blaze_world_friction_drag",
            Kernel::Kick => "blaze_kick",
            Kernel::KickRotation => "blaze_kick_rotation",
            Kernel::StatsPartials => "blaze_stats_partials",
            Kernel::PackAos => "blaze_pack_aos",
            Kernel::ContactsPoly => "blaze_contacts_poly",
            Kernel::ContactsPolyFriction => "blaze_contacts_poly_friction",
            Kernel::WorldPoly => "blaze_world_poly",
            Kernel::WorldPolyFriction => "blaze_world_poly_friction",
            Kernel::WorldPolyDrag => "blaze_world_poly_drag",
            Kernel::WorldPolyFrictionDrag => "blaze_world_poly_friction_drag",
            Kernel::KickGeneral => "blaze_kick_general",
            Kernel::Discharge => "blaze_discharge",
            Kernel::ContactsDynParent => "blaze_contacts_dyn_parent",
            Kernel::ContactsDynParentFriction => "blaze_contacts_dyn_parent_friction",
            Kernel::ContactsDynChild => "blaze_contacts_dyn_child",
            Kernel::ContactsDynChildFriction => "blaze_contacts_dyn_child_friction",
            Kernel::ContactsDynGather => "blaze_contacts_dyn_gather",
        }
    }
}
