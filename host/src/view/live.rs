//! The live view attached to a run: an [`Observer`] of the run loop that
//! publishes frames to the [`ViewServer`] and applies the viewers'
//! steering between steps, each command logged with its step in the run's
//! `steering.log`, so that a steered run can be reproduced.
//!
//! The run never waits for a viewer: a frame is read back only when the
//! server wants one (a viewer is connected and the frame interval passed),
//! and a paused run waits here, between two steps, for a resume or a step.
//! Inspected particles are read and answered between steps too, only
//! when a viewer has asked. The backend quantizes a frame's particles
//! where its state lives (on the GPU, one copy of 14 bytes a particle),
//! and frames are spaced so that building them, on the run's thread and
//! on the device's stream, takes at most [`FRAME_SHARE`] of the run's
//! wall time.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::backend::Backend;
use crate::engine::run::{write_final, Observer};
use crate::error::{Error, Result};

use super::command::Command;
use super::frame::{DischargeReading, Frame, PackedParticles};
use super::inspect::particle_json;
use super::pool::BytePool;
use super::ViewServer;

/// The largest share of wall time a running simulation spends building
/// frames for viewers, on its own thread and on the device's stream: the
/// slowdown a viewer may cost a run (issue 28 allows 5 %). With the
/// stream's part counted the share and the slowdown agree
/// (bench/RESULTS.md, 2026-12-25).
pub const FRAME_SHARE: f64 = 0.05;

/// How often a paused run looks for commands.
const PAUSED_POLL: Duration = Duration::from_millis(20);

pub struct LiveView {
    server: ViewServer,
    domain: ([f64; 3], [f64; 3]),
    gravity: [f64; 3],
    paused: bool,
    /// Steps left before pausing again (a `step` command).
    budget: Option<u64>,
    max_steps_per_frame: Option<u64>,
    steps_since_frame: u64,
    log: Option<std::fs::File>,
    last: (Instant, u64),
    /// How long the last frame took to build, and when it was done.
    build: (Duration, Instant),
    /// Frames built so far, the run's time spent building them, and the
    /// device's ([`Backend::frame_device_time`]).
    built: (u64, Duration, Duration),
    /// The frame whose arrays are on their way back from the backend,
    /// and the run's time spent on it so far.
    pending: Option<(Frame, Duration)>,
    /// The speed the last frame's fastest particle had: the next frame's
    /// speeds are quantized over it (none before the first frame).
    speed_scale: Option<f32>,
    /// The arrays of frames the viewers are done with, to copy the next
    /// frames into.
    pool: BytePool,
}

impl LiveView {
    /// `gravity` and `domain` as the model has them.
    pub fn new(server: ViewServer, gravity: [f64; 3], domain: ([f64; 3], [f64; 3])) -> Self {
        LiveView {
            server,
            domain,
            gravity,
            paused: false,
            budget: None,
            max_steps_per_frame: None,
            steps_since_frame: 0,
            log: None,
            last: (Instant::now(), 0),
            build: (Duration::ZERO, Instant::now()),
            built: (0, Duration::ZERO, Duration::ZERO),
            pending: None,
            speed_scale: None,
            pool: BytePool::default(),
        }
    }

    /// Starts paused: the run waits at step 0 for a viewer's resume or
    /// step.
    pub fn paused(self) -> Self {
        LiveView {
            paused: true,
            ..self
        }
    }

    pub fn server(&self) -> &ViewServer {
        &self.server
    }

    /// The frames built so far, the time the run spent building them
    /// (reading the state back and converting it; the encoding is the
    /// sessions' work, off the run's thread), and the time they held the
    /// device's stream.
    pub fn frames_built(&self) -> (u64, Duration, Duration) {
        self.built
    }

    /// The frame of the backend's current state, started on the backend
    /// ([`Backend::frame_start`]): its statistics and particles are not
    /// yet in it ([`Self::collect`]). Speeds are quantized over the last
    /// frame's fastest, so that starting a frame waits for nothing (the
    /// first frame asks the backend's statistics).
    fn frame(&mut self, b: &mut dyn Backend, step: u64) -> Result<Frame> {
        let max_speed = match self.speed_scale {
            Some(v) => v,
            None => b.stats()?.max_speed as f32,
        };
        let n = b.n_particles();
        b.frame_start(self.domain, max_speed)?;
        let (t0, s0) = self.last;
        let dt = t0.elapsed().as_secs_f64();
        let rate = if dt > 0.0 && step > s0 {
            (step - s0) as f64 * n as f64 / dt
        } else {
            0.0
        };
        self.last = (Instant::now(), step);
        Ok(Frame {
            step,
            time: 0.0,
            rate,
            kinetic_energy: 0.0,
            discharge: None,
            gravity: self.gravity,
            paused: self.paused,
            domain: self.domain,
            particles: Vec::new(),
            packed: Some(PackedParticles {
                n,
                max_speed,
                bytes: Vec::new().into(),
            }),
        })
    }

    /// Whether to start a frame now: none is on its way, a viewer wants
    /// one and the last build is a small enough share of the time since (a
    /// paused run is not slowed by frames, so it does not ask).
    fn frame_due(&self) -> bool {
        let (cost, done) = self.build;
        let spaced = self.paused
            || done.elapsed().as_secs_f64() * FRAME_SHARE
                >= cost.as_secs_f64() * (1.0 - FRAME_SHARE);
        self.pending.is_none() && self.server.wants_frame() && spaced
    }

    /// Starts the frame of this step; the run steps on while its arrays
    /// come back ([`Self::collect`]).
    fn start(&mut self, b: &mut dyn Backend, step: u64) -> Result<()> {
        let t = Instant::now();
        let f = self.frame(b, step)?;
        self.pending = Some((f, t.elapsed()));
        self.steps_since_frame = 0;
        Ok(())
    }

    /// Publishes the frame on its way once its arrays are back (at once
    /// with `wait`).
    fn collect(&mut self, b: &mut dyn Backend, wait: bool) -> Result<()> {
        if self.pending.is_none() {
            return Ok(());
        }
        let t = Instant::now();
        let mut bytes = self.pool.take();
        let Some(s) = b.frame_take(wait, &mut bytes)? else {
            self.pool.give_back(bytes);
            return Ok(());
        };
        let Some((mut f, spent)) = self.pending.take() else {
            return Ok(());
        };
        f.time = s.time;
        f.kinetic_energy = s.ke_trans + s.ke_rot;
        f.discharge = (s.discharged > 0).then_some(DischargeReading {
            mass: s.discharged_mass,
            flow_rate: s.flow_rate,
        });
        if let Some(p) = f.packed.as_mut() {
            p.bytes = self.pool.hold(bytes);
        }
        self.speed_scale = Some(s.max_speed as f32);
        // Frames are spaced by the stream's part too: the steps waited
        // behind it.
        let (run, device) = (spent + t.elapsed(), b.frame_device_time());
        self.build = (run + device, Instant::now());
        let (frames, on_run, on_device) = self.built;
        self.built = (frames + 1, on_run + run, on_device + device);
        self.server.publish(f);
        Ok(())
    }

    /// Applies one command between steps and logs it; whether it changed
    /// the physics.
    fn apply(&mut self, c: &Command, b: &mut dyn Backend, step: u64, dir: &Path) -> Result<bool> {
        let physics = matches!(c, Command::OpenGate { .. } | Command::Gravity(_));
        match c {
            Command::Pause => self.paused = true,
            Command::Resume => (self.paused, self.budget) = (false, None),
            Command::Step { steps } => (self.paused, self.budget) = (false, Some(*steps)),
            Command::MaxStepsPerFrame(k) => self.max_steps_per_frame = *k,
            // Every gate: the scene's gates open together.
            Command::OpenGate { .. } => b.open_gates_now()?,
            Command::Gravity(g) => {
                b.set_gravity(*g)?;
                self.gravity = *g;
            }
            Command::SaveSnapshot => {
                write_final(&dir.join(format!("snapshot_{step:08}.csv")), b)?;
            }
            // The page saves the picture it draws; the run has none.
            Command::SavePng => {}
            // Sessions keep these (an inspection goes to the inspector),
            // never the queue; one that came here steers nothing and is
            // not logged.
            Command::Inspect { .. } | Command::Drawn { .. } => return Ok(false),
        }
        self.log_line(dir, step, c)?;
        Ok(physics)
    }

    fn log_line(&mut self, dir: &Path, step: u64, c: &Command) -> Result<()> {
        let path = dir.join("steering.log");
        if self.log.is_none() {
            let f = std::fs::File::create(&path).map_err(|source| Error::Write {
                path: path.clone(),
                source,
            })?;
            self.log = Some(f);
        }
        if let Some(f) = self.log.as_mut() {
            writeln!(f, "{step} {}", c.to_json())
                .map_err(|source| Error::Write { path, source })?;
        }
        Ok(())
    }

    /// Answers the inspections waiting, each with its particle's state
    /// now.
    fn inspect(&mut self, b: &mut dyn Backend, step: u64) -> Result<()> {
        let asked = self.server.take_inspections();
        if asked.is_empty() {
            return Ok(());
        }
        let ids: Vec<u32> = asked.iter().map(|&(_, id)| id).collect();
        let rows = b.trace(&ids)?;
        for ((session, _), row) in asked.iter().zip(&rows) {
            self.server.answer(*session, particle_json(row, step));
        }
        Ok(())
    }

    fn drain(&mut self, b: &mut dyn Backend, step: u64, dir: &Path) -> Result<bool> {
        self.inspect(b, step)?;
        let mut physics = false;
        for c in self.server.drain_commands() {
            physics |= self.apply(&c, b, step, dir)?;
        }
        Ok(physics)
    }

    /// Whether the run may take its next step now.
    fn may_step(&self) -> bool {
        let held = self
            .max_steps_per_frame
            .is_some_and(|k| self.server.clients() > 0 && self.steps_since_frame >= k);
        !self.paused && !held
    }
}

impl Observer for LiveView {
    fn between_steps(&mut self, b: &mut dyn Backend, step: u64, dir: &Path) -> Result<bool> {
        let mut physics = self.drain(b, step, dir)?;
        if self.budget == Some(0) {
            (self.paused, self.budget) = (true, None);
        }
        self.collect(b, false)?;
        if self.frame_due() {
            self.start(b, step)?;
        }
        while !self.may_step() {
            self.collect(b, true)?;
            std::thread::sleep(PAUSED_POLL);
            physics |= self.drain(b, step, dir)?;
            if self.frame_due() {
                self.start(b, step)?;
                self.collect(b, true)?;
            }
        }
        self.steps_since_frame += 1;
        if let Some(k) = self.budget.as_mut() {
            *k = k.saturating_sub(1);
        }
        Ok(physics)
    }
}
