//! The `[output]` and `[render]` sections: what a run writes (the
//! statistics and their interval, traced particles, frames and VTK
//! snapshots) and how frames are drawn.

use serde::Deserialize;

use super::{LoadOptions, Resolver};
use crate::engine::model::Discharge;
use crate::engine::plan::{Checkpoints, OutputPlan, StatKind, DEFAULT_CHECKPOINTS};
use crate::error::Result;
use crate::io::render::RenderSpec;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct OutputSpec {
    #[serde(default = "default_stats_interval")]
    stats_interval: u64,
    #[serde(default)]
    stats: Option<Vec<String>>,
    #[serde(default)]
    trace: Vec<u64>,
    /// Steps between rendered frames (frames/frame_STEP.png).
    #[serde(default)]
    frame_interval: Option<u64>,
    /// Steps between VTK snapshots (vtk/snap_STEP.vtu, vtk/series.pvd).
    #[serde(default)]
    vtk_interval: Option<u64>,
    /// Steps (an integer) or wall time ("10 min", "300 s", "2 h") between
    /// checkpoints, or "never"; the default is [`DEFAULT_CHECKPOINTS`].
    #[serde(default)]
    checkpoint_interval: Option<Interval>,
}

/// A count of steps or a wall time with its unit.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Interval {
    Steps(i64),
    Text(String),
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            stats_interval: default_stats_interval(),
            stats: None,
            trace: Vec::new(),
            frame_interval: None,
            vtk_interval: None,
            checkpoint_interval: None,
        }
    }
}

fn default_stats_interval() -> u64 {
    100
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RenderSection {
    eye: Option<[f64; 3]>,
    look_at: Option<[f64; 3]>,
    up: Option<[f64; 3]>,
    fov: Option<f64>,
    width: Option<u32>,
    height: Option<u32>,
    color: Option<String>,
    layers: Option<u32>,
    speed_max: Option<f64>,
}

/// What the output sections are checked against.
pub(super) struct Context<'a> {
    pub(super) opts: &'a LoadOptions,
    pub(super) discharge: Option<Discharge>,
    pub(super) domain: ([f64; 3], [f64; 3]),
    pub(super) n_particles: usize,
    /// Some contact law has tangential history (a contact store).
    pub(super) history: bool,
}

impl Resolver<'_> {
    /// The plan, without the scene text (the caller has it).
    pub(super) fn output_plan(
        &self,
        out: &OutputSpec,
        render: &RenderSection,
        cx: &Context,
    ) -> Result<OutputPlan> {
        if out.stats_interval == 0 {
            return Err(self.bad("output.stats_interval", 0, "must be at least 1"));
        }
        let stats = self.stats(out, cx.discharge, cx.history)?;
        for (f, v) in [
            ("output.frame_interval", out.frame_interval),
            ("output.vtk_interval", out.vtk_interval),
        ] {
            if v == Some(0) {
                return Err(self.bad(f, 0, "must be at least 1"));
            }
        }
        let render = self.render(render, cx.domain)?;
        let trace = self.trace(out, cx.opts, cx.n_particles)?;
        Ok(OutputPlan {
            stats_interval: out.stats_interval,
            stats,
            frame_interval: out.frame_interval,
            vtk_interval: out.vtk_interval,
            render,
            trace,
            scene_text: String::new(),
            checkpoints: self.checkpoints(out.checkpoint_interval.as_ref())?,
        })
    }

    /// `output.checkpoint_interval`: steps, a wall time or "never".
    fn checkpoints(&self, v: Option<&Interval>) -> Result<Checkpoints> {
        const FIELD: &str = "output.checkpoint_interval";
        let text = match v {
            None => return Ok(DEFAULT_CHECKPOINTS),
            Some(Interval::Steps(k)) if *k >= 1 => return Ok(Checkpoints::Steps(*k as u64)),
            Some(Interval::Steps(k)) => {
                return Err(self.bad(FIELD, k, "must be at least 1 step (or \"never\")"))
            }
            Some(Interval::Text(t)) => t,
        };
        if text.trim() == "never" {
            return Ok(Checkpoints::Never);
        }
        let bad = || {
            self.bad(
                FIELD,
                format!("\"{text}\""),
                "must be a step count, a wall time such as \"10 min\", \"300 s\" or \"2 h\", or \"never\"",
            )
        };
        let (num, unit) = text.trim().split_once(' ').ok_or_else(bad)?;
        let scale = match unit.trim() {
            "s" => 1.0,
            "min" => 60.0,
            "h" => 3600.0,
            _ => return Err(bad()),
        };
        let secs = num.parse::<f64>().map_err(|_| bad())? * scale;
        match std::time::Duration::try_from_secs_f64(secs) {
            Ok(d) if secs >= 1.0 => Ok(Checkpoints::Wall(d)),
            _ => Err(self.bad(FIELD, format!("\"{text}\""), "must be at least 1 s")),
        }
    }

    /// The statistics columns: all (discharge only with a `[discharge]`
    /// section, the contact store's overflow only with one) or those
    /// named, each once.
    fn stats(
        &self,
        out: &OutputSpec,
        discharge: Option<Discharge>,
        history: bool,
    ) -> Result<Vec<StatKind>> {
        let Some(names) = &out.stats else {
            return Ok(StatKind::ALL
                .iter()
                .copied()
                .filter(|k| *k != StatKind::Discharge || discharge.is_some())
                .filter(|k| *k != StatKind::ContactOverflow || history)
                .collect());
        };
        let mut v = Vec::new();
        for (i, n) in names.iter().enumerate() {
            let k = StatKind::from_name(n).ok_or_else(|| {
                self.bad(
                    format!("output.stats[{i}]"),
                    format!("\"{n}\""),
                    format!(
                        "unknown statistic (known: {:?})",
                        StatKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>()
                    ),
                )
            })?;
            if k == StatKind::Discharge && discharge.is_none() {
                return Err(self.bad(
                    format!("output.stats[{i}]"),
                    format!("\"{n}\""),
                    "needs a [discharge] section",
                ));
            }
            if !v.contains(&k) {
                v.push(k);
            }
        }
        Ok(v)
    }

    /// The camera and colouring, framing the domain unless given.
    fn render(&self, r: &RenderSection, domain: ([f64; 3], [f64; 3])) -> Result<RenderSpec> {
        let mut render = RenderSpec::framing(domain.0, domain.1);
        if let Some(v) = r.eye {
            render.eye = self.finite3("render.eye", v)?;
        }
        if let Some(v) = r.look_at {
            render.look_at = self.finite3("render.look_at", v)?;
        }
        if let Some(v) = r.up {
            render.up = self.finite3("render.up", v)?;
        }
        if let Some(v) = r.fov {
            if !(v > 0.0 && v < 170.0) {
                return Err(self.bad("render.fov", v, "must lie in (0, 170) degrees"));
            }
            render.fov = v;
        }
        for (f, v, slot) in [
            ("render.width", r.width, &mut render.width),
            ("render.height", r.height, &mut render.height),
        ] {
            if let Some(v) = v {
                if !(1..=16384).contains(&v) {
                    return Err(self.bad(f, v, "must lie in 1..=16384 pixels"));
                }
                *slot = v;
            }
        }
        if let Some(c) = &r.color {
            render.color = c
                .parse()
                .map_err(|e: String| self.bad("render.color", format!("\"{c}\""), e))?;
        }
        if let Some(l) = r.layers {
            if l == 0 {
                return Err(self.bad("render.layers", 0, "must be at least 1"));
            }
            render.layers = l;
        }
        if let Some(v) = r.speed_max {
            render.speed_max = self.non_negative("render.speed_max", v)?;
        }
        Ok(render)
    }

    /// Traced ids, the scene's then `--trace`'s, each once.
    fn trace(&self, out: &OutputSpec, opts: &LoadOptions, n: usize) -> Result<Vec<u32>> {
        let mut trace: Vec<u32> = Vec::new();
        for (i, &id) in out.trace.iter().chain(opts.trace.iter()).enumerate() {
            if id >= n as u64 {
                let field = if i < out.trace.len() {
                    format!("output.trace[{i}]")
                } else {
                    "--trace".to_string()
                };
                return Err(self.bad(
                    field,
                    id,
                    format!("no such particle: ids run from 0 to {}", n - 1),
                ));
            }
            if !trace.contains(&(id as u32)) {
                trace.push(id as u32);
            }
        }
        Ok(trace)
    }
}
