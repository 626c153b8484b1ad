//! `blaze run`: steps a model to its end and writes the outputs.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::backend::{Backend, StepStats};
use crate::error::{Error, Result};
use crate::guard::{Guard, GUARD_INTERVAL};
use crate::model::Model;
use crate::output::{
    particle_line, stats_header, stats_line, write_atomic, AtomicFile, PARTICLE_HEADER,
};
use crate::sim::{build_backend, Device, Precision};

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub out_dir: PathBuf,
    pub device: Device,
    pub precision: Precision,
}

/// Progress, reported about ten times a second.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub steps_done: u64,
    pub steps_total: u64,
    pub particle_steps_per_s: f64,
}

#[derive(Clone, Debug)]
pub struct RunSummary {
    pub backend: String,
    pub steps: u64,
    pub particles: usize,
    pub wall_time: Duration,
    pub particle_steps_per_s: f64,
    /// Run-time warnings (each cause once), see [`crate::guard`].
    pub warnings: Vec<String>,
}

/// Runs `model` and writes `stats.csv`, `final.csv`, `scene.toml` and, when
/// particles are traced, `trace.csv` into `opts.out_dir`. The backend (and
/// with it every check of the initial state) is built before the directory
/// is created, so bad input leaves nothing behind.
pub fn run_model(
    model: &Model,
    opts: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary> {
    let mut backend = build_backend(model, opts.device, opts.precision)?;
    let dir = &opts.out_dir;
    std::fs::create_dir_all(dir).map_err(|source| Error::Write {
        path: dir.clone(),
        source,
    })?;
    write_atomic(&dir.join("scene.toml"), model.scene_text.as_bytes())?;

    let mut stats = AtomicFile::create(&dir.join("stats.csv"))?;
    stats.write_line(&stats_header(&model.stats))?;
    let mut trace = if model.trace.is_empty() {
        None
    } else {
        let mut t = AtomicFile::create(&dir.join("trace.csv"))?;
        t.write_line(&format!("step,time_s,{PARTICLE_HEADER}"))?;
        Some(t)
    };
    let record = |b: &mut dyn Backend,
                  stats: &mut AtomicFile,
                  trace: &mut Option<AtomicFile>|
     -> Result<StepStats> {
        let s = b.stats()?;
        stats.write_line(&stats_line(&s, &model.stats))?;
        if let Some(t) = trace.as_mut() {
            for row in b.trace(&model.trace)? {
                t.write_line(&format!(
                    "{},{:.9e},{}",
                    s.step,
                    s.time,
                    particle_line(&row)
                ))?;
            }
        }
        Ok(s)
    };
    let initial = record(backend.as_mut(), &mut stats, &mut trace)?;
    let mut guard = Guard::new(model, &initial);
    guard.check(&initial, backend.as_mut())?;

    let start = Instant::now();
    let mut last_report = start;
    let n = model.n_particles() as f64;
    for step in 1..=model.steps {
        backend.step()?;
        let recorded = if step % model.stats_interval == 0 || step == model.steps {
            Some(record(backend.as_mut(), &mut stats, &mut trace)?)
        } else {
            None
        };
        if step % GUARD_INTERVAL == 0 || recorded.is_some() {
            let s = match recorded {
                Some(s) => s,
                None => backend.stats()?,
            };
            guard.check(&s, backend.as_mut())?;
        }
        let now = Instant::now();
        if now - last_report >= Duration::from_millis(100) || step == model.steps {
            last_report = now;
            let rate = n * step as f64 / (now - start).as_secs_f64().max(1e-9);
            progress(Progress {
                steps_done: step,
                steps_total: model.steps,
                particle_steps_per_s: rate,
            });
        }
    }
    let wall_time = start.elapsed();

    stats.commit()?;
    if let Some(t) = trace {
        t.commit()?;
    }
    write_final(&dir.join("final.csv"), backend.as_mut())?;
    Ok(RunSummary {
        backend: backend.describe(),
        steps: model.steps,
        particles: model.n_particles(),
        wall_time,
        particle_steps_per_s: n * model.steps as f64 / wall_time.as_secs_f64().max(1e-9),
        warnings: guard.warnings,
    })
}

fn write_final(path: &Path, backend: &mut dyn Backend) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_line(PARTICLE_HEADER)?;
    for row in backend.snapshot()? {
        f.write_line(&particle_line(&row))?;
    }
    f.commit()
}
