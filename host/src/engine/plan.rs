//! [`OutputPlan`]: what a run writes and how often, apart from the physics
//! it runs ([`crate::engine::model::Model`]). The scene resolver produces
//! both; a backend never sees the plan. Read-only once resolved, as the
//! model is.

use crate::io::render::RenderSpec;

/// What a run writes: `stats.csv` and its columns, `trace.csv`, frames,
/// VTK snapshots, and the scene copied beside them.
#[derive(Clone, Debug)]
pub struct OutputPlan {
    /// Steps between rows of `stats.csv`.
    pub stats_interval: u64,
    /// Its columns, in order.
    pub stats: Vec<StatKind>,
    /// Steps between rendered frames and between VTK snapshots.
    pub frame_interval: Option<u64>,
    pub vtk_interval: Option<u64>,
    /// How frames are drawn (and `blaze render`'s defaults).
    pub render: RenderSpec,
    /// Particle ids written to `trace.csv` at every statistics row.
    pub trace: Vec<u32>,
    /// The scene file's text, copied into the output directory.
    pub scene_text: String,
    /// When the run writes `checkpoint.bin` on its way (it always writes
    /// one at its end).
    pub checkpoints: Checkpoints,
}

/// How often a run takes a checkpoint (`output.checkpoint_interval`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Checkpoints {
    /// Every so many steps (rounded up to a step a checkpoint can be taken
    /// at, see [`crate::engine::run`]).
    Steps(u64),
    /// At the first such step after so much wall time since the last.
    Wall(std::time::Duration),
    /// Only at the end.
    Never,
}

/// The default: a run killed at any moment loses at most about this much
/// wall time of work.
pub const DEFAULT_CHECKPOINTS: Checkpoints = Checkpoints::Wall(std::time::Duration::from_secs(300));

/// A column of `stats.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatKind {
    KeTrans,
    KeRot,
    PeGrav,
    Contacts,
    WallContacts,
    Coordination,
    MaxOverlap,
    MaxOverlapRatio,
    MaxSpeed,
    CentreOfMass,
    /// Needs a `[discharge]` section.
    Discharge,
    /// Contacts without a slot in the contact store (scenes with history).
    ContactOverflow,
}

impl StatKind {
    pub const ALL: [StatKind; 12] = [
        StatKind::KeTrans,
        StatKind::KeRot,
        StatKind::PeGrav,
        StatKind::Contacts,
        StatKind::WallContacts,
        StatKind::Coordination,
        StatKind::MaxOverlap,
        StatKind::MaxOverlapRatio,
        StatKind::MaxSpeed,
        StatKind::CentreOfMass,
        StatKind::Discharge,
        StatKind::ContactOverflow,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StatKind::KeTrans => "ke_trans",
            StatKind::KeRot => "ke_rot",
            StatKind::PeGrav => "pe_grav",
            StatKind::Contacts => "contacts",
            StatKind::WallContacts => "wall_contacts",
            StatKind::Coordination => "coordination",
            StatKind::MaxOverlap => "max_overlap",
            StatKind::MaxOverlapRatio => "max_overlap_ratio",
            StatKind::MaxSpeed => "max_speed",
            StatKind::CentreOfMass => "centre_of_mass",
            StatKind::Discharge => "discharge",
            StatKind::ContactOverflow => "contact_overflow",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        StatKind::ALL.iter().copied().find(|k| k.name() == name)
    }

    /// Header columns, with units.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            StatKind::KeTrans => &["ke_trans_J"],
            StatKind::KeRot => &["ke_rot_J"],
            StatKind::PeGrav => &["pe_grav_J"],
            StatKind::Contacts => &["contacts"],
            StatKind::WallContacts => &["wall_contacts"],
            StatKind::Coordination => &["coordination"],
            StatKind::MaxOverlap => &["max_overlap_m"],
            StatKind::MaxOverlapRatio => &["max_overlap_per_radius"],
            StatKind::MaxSpeed => &["max_speed_m_per_s"],
            StatKind::CentreOfMass => &["com_x_m", "com_y_m", "com_z_m"],
            StatKind::Discharge => &["discharged", "discharged_mass_kg", "flow_rate_kg_per_s"],
            StatKind::ContactOverflow => &["contact_overflow"],
        }
    }
}
