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
}

impl Kernel {
    pub const ALL: [Kernel; 20] = [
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
        }
    }
}
