//! Runs in pieces: `blaze run --until T` stops a run at simulated time T
//! (its `final.csv` is then a checkpoint), and `blaze run --resume DIR`
//! carries on from such a run. The earlier run's `final.csv` becomes the
//! initial state, the last row of its `stats.csv` the starting step, and
//! its statistics rows the head of the new `stats.csv`, so the pieces plot
//! as one run. A long scene (the million-prism packing) can so be run one
//! batch job at a time.

use std::path::Path;

use blaze_kernels::discharge::REMOVED;

use crate::model::Model;
use crate::output::{read_particles, stats_header, StatsTable};
use crate::{Error, Result};

/// What a resumed run takes from the run it continues.
#[derive(Clone, Debug, Default)]
pub struct Resume {
    /// The earlier run's statistics rows before its last one (the new run
    /// writes that step's row itself), without the header.
    pub stats_rows: Vec<String>,
    /// (time, discharged mass) of those rows, for the flow rate's window;
    /// empty without a discharge.
    pub discharge_history: Vec<(f64, f64)>,
}

/// Stops `model` at simulated time `until` (seconds), rounded to a step.
pub fn stop_at(model: &mut Model, until: f64) -> Result<()> {
    let bad = |reason: String| Error::BadOption {
        option: "--until".into(),
        value: until.to_string(),
        reason,
    };
    if !until.is_finite() || until <= 0.0 {
        return Err(bad("must be a time in seconds above 0".into()));
    }
    let step = (until / model.dt).round() as u64;
    if step <= model.start_step {
        return Err(bad(format!(
            "the run starts at t = {:.6} s (step {}); stop after that",
            model.start_step as f64 * model.dt,
            model.start_step
        )));
    }
    model.steps = model.steps.min(step);
    Ok(())
}

/// Makes `model` start where the run in `dir` (of the same scene) ended.
pub fn resume(model: &mut Model, dir: &Path) -> Result<Resume> {
    let final_csv = dir.join("final.csv");
    let stats_csv = dir.join("stats.csv");
    let option = |reason: String| Error::BadOption {
        option: "--resume".into(),
        value: dir.display().to_string(),
        reason,
    };
    if !final_csv.is_file() {
        return Err(option(
            "no final.csv there (a run that a guard stopped leaves failed.csv, which is not a checkpoint)"
                .into(),
        ));
    }
    let rows = read_particles(&final_csv)?;
    let file = final_csv.display().to_string();
    let value = |field: String, value: String, reason: String| Error::SceneValue {
        file: file.clone(),
        field,
        value,
        reason,
    };
    if rows.len() != model.particles.len() {
        return Err(value(
            "rows".into(),
            rows.len().to_string(),
            format!("{} has {} particles", model.source, model.particles.len()),
        ));
    }
    // A particle removed at a discharge plane carries the mark.
    let removes = model.discharge.is_some_and(|d| d.remove);
    for (k, (row, p)) in rows.iter().zip(&model.particles).enumerate() {
        if row.id as usize != k {
            return Err(value(
                format!("line {}: id", k + 2),
                row.id.to_string(),
                format!("expected {k}: rows are in id order"),
            ));
        }
        if row.ptype & REMOVED != 0 && !removes {
            return Err(value(
                format!("line {}: type", k + 2),
                row.ptype.to_string(),
                format!(
                    "particle {k} was removed at a discharge plane, and {} removes none",
                    model.source
                ),
            ));
        }
        if row.ptype & !REMOVED != p.ptype {
            return Err(value(
                format!("line {}: type", k + 2),
                row.ptype.to_string(),
                format!(
                    "particle {k} is of type {} in {}: not a run of this scene",
                    p.ptype, model.source
                ),
            ));
        }
    }

    let text = std::fs::read_to_string(&stats_csv)
        .map_err(|e| option(format!("cannot read {}: {e}", stats_csv.display())))?;
    let mut lines = text.lines();
    let header = stats_header(&model.stats);
    let syntax = |message: String| Error::SceneSyntax {
        file: stats_csv.display().to_string(),
        message,
    };
    if lines.next() != Some(header.as_str()) {
        return Err(syntax(format!(
            "the first line must be this scene's statistics header, {header}"
        )));
    }
    // The rows are copied as written; the table checks every one is numbers.
    let mut stats_rows: Vec<String> = lines.map(str::to_owned).collect();
    let mut table = StatsTable::parse(&text, &stats_csv)?;
    stats_rows.pop();
    let last = table
        .rows
        .pop()
        .ok_or_else(|| syntax("no statistics rows".into()))?;
    let step = match last.first() {
        Some(&s) if s >= 0.0 && s.fract() == 0.0 => s as u64,
        _ => {
            return Err(syntax(format!(
                "last row: the step is not a whole number: {last:?}"
            )))
        }
    };
    if step >= model.steps {
        return Err(option(format!(
            "that run ended at step {step}, and {} has {} steps: nothing left to run",
            model.source, model.steps
        )));
    }

    let discharge_history = match (table.column("time_s"), table.column("discharged_mass_kg")) {
        (Some(t), Some(m)) => t.into_iter().zip(m).collect(),
        _ => Vec::new(),
    };

    for (p, row) in model.particles.iter_mut().zip(&rows) {
        p.ptype = row.ptype;
        p.pos = row.pos;
        p.vel = row.vel;
        p.orientation = row.quat;
        p.angvel = row.angvel;
    }
    model.start_step = step;
    // Gates open inside `step()`, which the initial forces come before: a
    // gate due by now must be open already, or the resumed bed meets it.
    model.mesh_grid.open_gates(step as f64 * model.dt);
    Ok(Resume {
        stats_rows,
        discharge_history,
    })
}
