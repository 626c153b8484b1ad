//! The replay of a finished run: its `final.csv` as one frame, with the
//! scene from the run's own `scene.toml` and the last row of its
//! `stats.csv` for the step, the time and the readings.

use std::net::SocketAddr;
use std::path::Path;

use crate::backend::ParticleRow;
use crate::io::output::{read_particles, StatsTable};
use crate::scene::{load_scene, LoadOptions};
use crate::view::frame::{DischargeReading, Frame, FrameParticle};
use crate::view::scene::ViewScene;
use crate::view::{ViewError, ViewOptions, ViewServer};

/// The last row of a run's statistics, as far as a frame shows it.
#[derive(Debug, Default, PartialEq)]
struct LastStats {
    step: u64,
    time: f64,
    kinetic_energy: Option<f64>,
    discharge: Option<DischargeReading>,
}

fn last_stats(path: &Path) -> Option<LastStats> {
    let text = std::fs::read_to_string(path).ok()?;
    let table = StatsTable::parse(&text, path).ok()?;
    let last = |name: &str| table.column(name).and_then(|c| c.last().copied());
    let ke = match (last("ke_trans_J"), last("ke_rot_J")) {
        (Some(t), r) => Some(t + r.unwrap_or(0.0)),
        (None, r) => r,
    };
    Some(LastStats {
        step: last("step")? as u64,
        time: last("time_s")?,
        kinetic_energy: ke,
        discharge: last("discharged_mass_kg").map(|mass| DischargeReading {
            mass,
            flow_rate: last("flow_rate_kg_per_s").unwrap_or(0.0),
        }),
    })
}

/// The frame a finished run in `dir` ends with, its scene, and the rows of
/// `final.csv` it was made from.
pub fn replay_frame(dir: &Path) -> Result<(Frame, ViewScene, Vec<ParticleRow>), ViewError> {
    // The run checked its step already; a replay does not step.
    let opts = LoadOptions {
        force_dt: true,
        ..LoadOptions::default()
    };
    let model = load_scene(&dir.join("scene.toml"), &opts)?;
    let rows = read_particles(&dir.join("final.csv"))?;
    let stats = last_stats(&dir.join("stats.csv")).unwrap_or_default();
    let particles: Vec<FrameParticle> = rows.iter().map(FrameParticle::from_row).collect();
    // Without the statistics, the translational energy from the rows.
    let ke = stats.kinetic_energy.unwrap_or_else(|| {
        rows.iter()
            .filter_map(|r| model.types.get(r.ptype as usize).map(|t| (t.mass, r.vel)))
            .map(|(m, v)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
            .sum()
    });
    let frame = Frame {
        step: stats.step,
        time: stats.time,
        rate: 0.0,
        kinetic_energy: ke,
        discharge: stats.discharge,
        gravity: model.gravity,
        paused: true,
        domain: model.domain,
        particles,
        packed: None,
    };
    Ok((frame, ViewScene::from_model(&model), rows))
}

/// Serves the last frame of the finished run in `dir`; the caller keeps
/// the server (and the process) alive as long as the view is wanted.
/// Steering commands are accepted and queued as for a live run; a replay
/// has nothing to apply them to, so they are never drained. An inspected
/// particle is answered from `final.csv`.
pub fn serve_replay(
    dir: &Path,
    addr: SocketAddr,
    opts: &ViewOptions,
) -> Result<ViewServer, ViewError> {
    let (frame, scene, rows) = replay_frame(dir)?;
    let server = ViewServer::start(addr, scene, opts)?;
    server.serve_rows(frame.step, rows);
    server.publish(frame);
    Ok(server)
}
