//! `blaze run`: steps a model to its end and writes what its output plan
//! asks for.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::backend::{Backend, StepStats};
use crate::engine::checkpoint::CHECKPOINT_FILE;
use crate::engine::guard::{Guard, GUARD_INTERVAL};
use crate::engine::model::Model;
use crate::engine::plan::{Checkpoints, OutputPlan};
use crate::engine::sim::{build_backend, Device, Precision};
use crate::error::{Error, Result};
use crate::io::output::{
    particle_line, stats_header, stats_line, write_atomic, write_contacts, AtomicFile, LineLog,
    PARTICLE_HEADER,
};

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub out_dir: PathBuf,
    pub device: Device,
    pub precision: Precision,
    /// The run this one continues (`--resume`); the model's `start_step`
    /// says where.
    pub resume: Option<crate::engine::restart::Resume>,
    /// Stop cleanly at the first step after this much wall time
    /// (`--wall-limit`), with a statistics row there, as `--until` would:
    /// final.csv is then a checkpoint for `--resume`. For batch jobs with a
    /// time limit.
    pub wall_limit: Option<Duration>,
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
    /// Steps this run took (from the model's start step).
    pub steps: u64,
    /// The step it ended at: the model's end, or earlier where the wall
    /// limit cut it.
    pub last_step: u64,
    pub particles: usize,
    pub wall_time: Duration,
    pub particle_steps_per_s: f64,
    /// Run-time warnings (each cause once), see [`crate::engine::guard`].
    pub warnings: Vec<String>,
    /// Checkpoints written (on the way and at the end) and the wall time
    /// they took (those on the way within `wall_time`, the last after it).
    pub checkpoints: u32,
    pub checkpoint_time: Duration,
}

/// Runs `model` and writes `stats.csv`, `final.csv`, `checkpoint.bin`,
/// `scene.toml` and, when `output` traces particles, `trace.csv` into
/// `opts.out_dir`. The statistics and traces grow in place as the run goes,
/// and checkpoints are taken on the way as the plan asks, so a run killed
/// at any moment can be resumed from its last one. A run the guard
/// stops keeps its statistics and traces up to there and writes the state
/// it stopped in as `failed.csv` instead of `final.csv`. The backend (and
/// with it every check of the initial state) is built before the directory
/// is created, so bad input leaves nothing behind.
pub fn run_model(
    model: &Model,
    output: &OutputPlan,
    opts: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary> {
    run_model_observed(model, output, opts, progress, &mut NoObserver)
}

/// Something that looks at the run between steps and may steer it (the
/// live view): called before every step with the backend, after the
/// previous step's outputs were written.
pub trait Observer {
    /// May read the state, change it through the backend's steering
    /// methods, or hold the run (a pause) by not returning yet. Returns
    /// whether it changed the physics (gravity, gates), which restarts the
    /// guards' energy balance from the current state.
    fn between_steps(&mut self, backend: &mut dyn Backend, step: u64, dir: &Path) -> Result<bool>;
}

/// An observer that looks at nothing: a plain run.
pub struct NoObserver;

impl Observer for NoObserver {
    fn between_steps(&mut self, _: &mut dyn Backend, _: u64, _: &Path) -> Result<bool> {
        Ok(false)
    }
}

/// [`run_model`] with an [`Observer`] between the steps.
pub fn run_model_observed(
    model: &Model,
    output: &OutputPlan,
    opts: &RunOptions,
    progress: &mut dyn FnMut(Progress),
    observer: &mut dyn Observer,
) -> Result<RunSummary> {
    let mut backend = build_backend(model, opts.device, opts.precision)?;
    let dir = &opts.out_dir;
    std::fs::create_dir_all(dir).map_err(|source| Error::Write {
        path: dir.clone(),
        source,
    })?;
    write_atomic(&dir.join("scene.toml"), output.scene_text.as_bytes())?;

    let mut stats = LineLog::create(&dir.join("stats.csv"))?;
    stats.write_line(&stats_header(&output.stats))?;
    for row in opts.resume.iter().flat_map(|r| &r.stats_rows) {
        stats.write_line(row)?;
    }
    let mut trace = if output.trace.is_empty() {
        None
    } else {
        let mut t = LineLog::create(&dir.join("trace.csv"))?;
        t.write_line(&format!("step,time_s,{PARTICLE_HEADER}"))?;
        for row in opts.resume.iter().flat_map(|r| &r.trace_rows) {
            t.write_line(row)?;
        }
        Some(t)
    };
    let window = model.discharge.map(|d| d.window).unwrap_or(1.0);
    let mut meter = FlowMeter {
        history: opts
            .resume
            .as_ref()
            .map(|r| r.discharge_history.clone())
            .unwrap_or_default(),
    };
    let mut record = |b: &mut dyn Backend,
                      stats: &mut LineLog,
                      trace: &mut Option<LineLog>|
     -> Result<StepStats> {
        let mut s = b.stats()?;
        s.flow_rate = meter.rate(s.time, s.discharged_mass, window);
        stats.write_line(&stats_line(&s, &output.stats))?;
        if let Some(t) = trace.as_mut() {
            for row in b.trace(&output.trace)? {
                t.write_line(&format!(
                    "{},{:.9e},{}",
                    s.step,
                    s.time,
                    particle_line(&row)
                ))?;
            }
            t.flush()?;
        }
        stats.flush()?;
        Ok(s)
    };
    let mut visuals = Visuals::new(output, dir)?;
    visuals.maybe(model, model.start_step, backend.as_mut())?;
    let initial = record(backend.as_mut(), &mut stats, &mut trace)?;
    let mut guard = Guard::new(model, &initial);
    if let Some(ck) = &model.checkpoint {
        guard.continue_from(ck.guard);
    }
    let mut clock = CheckpointClock::new(model, output);
    // A guard that stops the run at its first state leaves its outputs as
    // one that stops it later does.
    let mut stopped = match guard.check(&initial, backend.as_mut()) {
        Ok(()) => None,
        Err(e @ Error::Simulation { .. }) => Some(e),
        Err(e) => return Err(e),
    };

    let start = Instant::now();
    let mut last_report = start;
    let n = model.n_particles() as f64;
    let mut last_step = model.steps;
    for step in model.start_step + 1..=model.steps {
        if stopped.is_some() {
            break;
        }
        // A simulation failure (a guard, a non-finite state) stops the loop;
        // any other error (I/O, the device) returns at once.
        let checked = (|| -> Result<bool> {
            if observer.between_steps(backend.as_mut(), step - 1, dir)? {
                guard.rebase(&backend.stats()?);
            }
            backend.step()?;
            visuals.maybe(model, step, backend.as_mut())?;
            let recorded = if step % output.stats_interval == 0 || step == model.steps {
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
            if step < model.steps && clock.due(step) {
                clock.time(|| checkpoint(dir, backend.as_mut(), &guard, &mut stats, &mut trace))?;
            }
            Ok(recorded.is_some())
        })();
        match checked {
            // A resumed run starts from the last row, so the cut writes one
            // where none was just written: waiting for the next regular row
            // overran the limit by up to 33 s in a settled bed of 10^6. The
            // cut waits for a step a checkpoint can be taken at (one after
            // which the grid is rebuilt: any, at the default interval).
            Ok(recorded)
                if opts.wall_limit.is_some_and(|w| start.elapsed() >= w)
                    && clock.can_take(step) =>
            {
                if !recorded {
                    record(backend.as_mut(), &mut stats, &mut trace)?;
                }
                last_step = step;
                break;
            }
            Ok(_) => {}
            Err(e @ Error::Simulation { .. }) => {
                stopped = Some(e);
                break;
            }
            Err(e) => return Err(e),
        }
        let now = Instant::now();
        if now - last_report >= Duration::from_millis(100) || step == model.steps {
            last_report = now;
            let rate = n * (step - model.start_step) as f64 / (now - start).as_secs_f64().max(1e-9);
            progress(Progress {
                steps_done: step,
                steps_total: model.steps,
                particle_steps_per_s: rate,
            });
        }
    }
    if let Some(e) = stopped {
        // What led there is what the user needs to find the cause: the
        // statistics and traces so far, and the state it stopped in.
        stats.sync()?;
        if let Some(t) = trace.as_mut() {
            t.sync()?;
        }
        write_final(&dir.join("failed.csv"), backend.as_mut())?;
        return Err(e);
    }
    let wall_time = start.elapsed();
    if last_step < model.steps {
        visuals.cut(model, last_step, backend.as_mut())?;
    }

    write_final(&dir.join("final.csv"), backend.as_mut())?;
    if model.flags.history {
        write_contacts(&dir.join("contacts.csv"), &backend.contact_store()?)?;
    }
    if clock.can_take(last_step) {
        clock.time(|| checkpoint(dir, backend.as_mut(), &guard, &mut stats, &mut trace))?;
    } else {
        // An earlier checkpoint would resume behind final.csv.
        remove_checkpoint(dir)?;
        stats.sync()?;
    }
    visuals.finish()?;
    crate::io::plot::plot_stats(&dir.join("stats.csv"), &dir.join("plots"))?;
    let steps = last_step - model.start_step;
    Ok(RunSummary {
        backend: backend.describe(),
        steps,
        last_step,
        particles: model.n_particles(),
        wall_time,
        particle_steps_per_s: n * steps as f64 / wall_time.as_secs_f64().max(1e-9),
        warnings: guard.warnings,
        checkpoints: clock.written,
        checkpoint_time: clock.spent,
    })
}

/// When checkpoints are due. One is taken only after a step that the
/// model allows ([`Model::checkpoint_period`]), and on the way only at a
/// statistics row,
/// so that a resumed run's `stats.csv` equals the unbroken run's.
struct CheckpointClock {
    every: Checkpoints,
    sort: u64,
    /// Steps a checkpoint on the way may fall on: the least common multiple
    /// of the statistics interval and the checkpoint period.
    align: u64,
    last: Instant,
    written: u32,
    spent: Duration,
}

impl CheckpointClock {
    fn new(model: &Model, output: &OutputPlan) -> Self {
        let (a, b) = (output.stats_interval.max(1), model.checkpoint_period());
        let gcd = |mut x: u64, mut y: u64| {
            while y != 0 {
                (x, y) = (y, x % y);
            }
            x
        };
        CheckpointClock {
            every: output.checkpoints,
            sort: b,
            align: (a / gcd(a, b)).saturating_mul(b),
            last: Instant::now(),
            written: 0,
            spent: Duration::ZERO,
        }
    }

    /// Takes a checkpoint with `take`, counting it and its wall time.
    fn time(&mut self, take: impl FnOnce() -> Result<()>) -> Result<()> {
        let t = Instant::now();
        take()?;
        self.written += 1;
        self.spent += t.elapsed();
        Ok(())
    }

    /// A checkpoint can be taken after `step`.
    fn can_take(&self, step: u64) -> bool {
        step % self.sort == 0
    }

    /// A checkpoint on the way is due after `step` (and the clock restarts).
    fn due(&mut self, step: u64) -> bool {
        if step % self.align != 0 {
            return false;
        }
        let due = match self.every {
            Checkpoints::Steps(k) => step % k.div_ceil(self.align).saturating_mul(self.align) == 0,
            Checkpoints::Wall(d) => self.last.elapsed() >= d,
            Checkpoints::Never => false,
        };
        if due {
            self.last = Instant::now();
        }
        due
    }
}

/// Takes a checkpoint: the statistics and traces on disk first, so that a
/// resume finds every row up to it.
fn checkpoint(
    dir: &Path,
    backend: &mut dyn Backend,
    guard: &Guard,
    stats: &mut LineLog,
    trace: &mut Option<LineLog>,
) -> Result<()> {
    stats.sync()?;
    if let Some(t) = trace.as_mut() {
        t.sync()?;
    }
    let mut ck = backend.checkpoint()?;
    ck.guard = guard.balance();
    ck.write(&dir.join(CHECKPOINT_FILE))
}

fn remove_checkpoint(dir: &Path) -> Result<()> {
    let path = dir.join(CHECKPOINT_FILE);
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::Write { path, source: e }),
        _ => Ok(()),
    }
}

/// Frames and VTK snapshots every so many steps.
struct Visuals {
    render: crate::io::render::RenderSpec,
    frames: Option<(u64, PathBuf)>,
    vtk: Option<(u64, PathBuf, VtkSeries)>,
}

/// The VTK snapshots written so far: (time, file name) each.
type VtkSeries = Vec<(f64, String)>;

impl Visuals {
    fn new(output: &OutputPlan, dir: &Path) -> Result<Self> {
        let mk = |sub: &str| -> Result<PathBuf> {
            let d = dir.join(sub);
            std::fs::create_dir_all(&d).map_err(|source| Error::Write {
                path: d.clone(),
                source,
            })?;
            Ok(d)
        };
        Ok(Visuals {
            render: output.render.clone(),
            frames: match output.frame_interval {
                Some(k) => Some((k, mk("frames")?)),
                None => None,
            },
            vtk: match output.vtk_interval {
                Some(k) => Some((k, mk("vtk")?, Vec::new())),
                None => None,
            },
        })
    }

    fn maybe(&mut self, model: &Model, step: u64, b: &mut dyn Backend) -> Result<()> {
        self.draw(model, step, b, |k| step % k == 0 || step == model.steps)
    }

    /// The last frame and snapshot of a run cut short, unless drawn already.
    fn cut(&mut self, model: &Model, step: u64, b: &mut dyn Backend) -> Result<()> {
        self.draw(model, step, b, |k| step % k != 0)
    }

    fn draw(
        &mut self,
        model: &Model,
        step: u64,
        b: &mut dyn Backend,
        due: impl Fn(u64) -> bool,
    ) -> Result<()> {
        let want_frame = self.frames.as_ref().is_some_and(|(k, _)| due(*k));
        let want_vtk = self.vtk.as_ref().is_some_and(|(k, _, _)| due(*k));
        if !(want_frame || want_vtk) {
            return Ok(());
        }
        let rows = b.snapshot()?;
        if let (true, Some((_, d))) = (want_frame, &self.frames) {
            let img = crate::io::render::render(
                model,
                &rows,
                &self.render,
                Some(step as f64 * model.dt),
            )?;
            crate::io::render::write_png(&img, &d.join(format!("frame_{step:08}.png")))?;
        }
        if let (true, Some((_, d, entries))) = (want_vtk, &mut self.vtk) {
            let name = format!("snap_{step:08}.vtu");
            crate::io::vtk::write_vtu(model, &rows, &d.join(&name))?;
            entries.push((step as f64 * model.dt, name));
        }
        Ok(())
    }

    fn finish(&self) -> Result<()> {
        if let Some((_, d, entries)) = &self.vtk {
            write_atomic(
                &d.join("series.pvd"),
                crate::io::vtk::pvd_text(entries).as_bytes(),
            )?;
        }
        Ok(())
    }
}

/// Discharged mass over time, for the rate over a sliding window.
#[derive(Default)]
pub struct FlowMeter {
    history: Vec<(f64, f64)>,
}

impl FlowMeter {
    /// Records (t, mass) and returns (mass(t) - mass(t - w)) / w, with
    /// mass(t - w) interpolated in the history; before a whole window has
    /// passed, the rate since the start.
    pub fn rate(&mut self, t: f64, mass: f64, w: f64) -> f64 {
        self.history.push((t, mass));
        let from = t - w;
        let h = &self.history;
        let Some(&(t0, m0)) = h.first() else {
            return 0.0;
        };
        if from <= t0 {
            return if t > t0 { (mass - m0) / (t - t0) } else { 0.0 };
        }
        let k = h.partition_point(|&(ti, _)| ti <= from);
        let (ta, ma) = h[k - 1];
        let (tb, mb) = h.get(k).copied().unwrap_or((t, mass));
        let m_from = if tb > ta {
            ma + (mb - ma) * (from - ta) / (tb - ta)
        } else {
            ma
        };
        (mass - m_from) / w
    }
}

/// Every particle's state in id order, written atomically (`final.csv`,
/// `failed.csv`, a steered run's snapshots).
pub fn write_final(path: &Path, backend: &mut dyn Backend) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_line(PARTICLE_HEADER)?;
    for row in backend.snapshot()? {
        f.write_line(&particle_line(&row))?;
    }
    f.commit()
}
