//! Runs in pieces: `blaze run --until T` stops a run at simulated time T,
//! `--wall-limit` after so much wall time, and a kill at any moment; `blaze
//! run --resume DIR` carries on from such a run. A run's `checkpoint.bin`
//! ([`crate::engine::checkpoint`], taken on the way and at the end) makes
//! the resumed run equal the unbroken one bit for bit: the earlier run's
//! statistics and trace rows before the checkpoint's step become the head
//! of the new files, so the pieces plot as one run. A long scene (the
//! million-prism packing) can so be run one batch job at a time.
//!
//! A run without `checkpoint.bin` (one written before checkpoints existed)
//! resumes from its `final.csv`, the last row of its `stats.csv` giving the
//! step (once checked against `final.csv`: the two must be of one step);
//! that resume is close, not exact.
//!
//! Both build a new model from the scene's, checking what they change
//! (the end step, the start step and state); a model is never altered in
//! place once resolved.

use std::path::Path;

use blaze_kernels::discharge::REMOVED;
use blaze_kernels::stats::particle_energy;
use blaze_kernels::{Rotation, Q};

use crate::backend::ParticleRow;
use crate::engine::checkpoint::{Checkpoint, CHECKPOINT_FILE};
use crate::engine::model::{ContactRecord, Model, ParticleInit};
use crate::engine::plan::OutputPlan;
use crate::engine::state::compensated_position;
use crate::io::output::{
    complete_lines, read_contacts, read_particles, stats_header, StatsTable, PARTICLE_HEADER,
};
use crate::{Error, Result};
use blaze_kernels::history::{NO_PARTNER, WALL_KEY};
use blaze_kernels::math::v3;

/// What a resumed run takes from the run it continues.
#[derive(Clone, Debug, Default)]
pub struct Resume {
    /// The earlier run's statistics rows before the step it resumes at
    /// (the new run writes that step's row itself), without the header.
    pub stats_rows: Vec<String>,
    /// Its `trace.csv` rows before that step, likewise.
    pub trace_rows: Vec<String>,
    /// (time, discharged mass) of those rows, for the flow rate's window;
    /// empty without a discharge.
    pub discharge_history: Vec<(f64, f64)>,
}

/// `model` stopped at simulated time `until` (seconds), rounded to a step.
pub fn stop_at(model: Model, until: f64) -> Result<Model> {
    let bad = |reason: String| Error::BadOption {
        option: "--until".into(),
        value: until.to_string(),
        reason,
    };
    if !until.is_finite() || until <= 0.0 {
        return Err(bad("must be a time in seconds above 0".into()));
    }
    // Rounded up to a step that a checkpoint can be taken at; a time past
    // the end is the end.
    let period = model.checkpoint_period();
    let at = (until / model.dt).round();
    let step = match at < model.steps as f64 {
        true => (at as u64).div_ceil(period).saturating_mul(period),
        false => model.steps,
    };
    if step <= model.start_step {
        return Err(bad(format!(
            "the run starts at t = {:.6} s (step {}); stop after that",
            model.start_step as f64 * model.dt,
            model.start_step
        )));
    }
    Ok(Model {
        steps: model.steps.min(step),
        ..model
    })
}

/// `model` started where the run in `dir` (of the same scene, written as
/// `output` plans) ended, and what the new run takes over from it.
pub fn resume(model: Model, output: &OutputPlan, dir: &Path) -> Result<(Model, Resume)> {
    if dir.join(CHECKPOINT_FILE).is_file() {
        return resume_exact(model, output, dir);
    }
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
    let header = stats_header(&output.stats);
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

    check_same_step(&model, &rows, &table.header, &last, step).map_err(
        |(field, value, reason)| Error::SceneValue {
            file: stats_csv.display().to_string(),
            field,
            value,
            reason,
        },
    )?;

    let discharge_history = match (table.column("time_s"), table.column("discharged_mass_kg")) {
        (Some(t), Some(m)) => t.into_iter().zip(m).collect(),
        _ => Vec::new(),
    };

    let contacts = if model.flags.history {
        checkpoint_contacts(&model, dir)?
    } else {
        Vec::new()
    };
    let resume = Resume {
        stats_rows,
        trace_rows: trace_rows(output, dir, step)?,
        discharge_history,
    };
    let model = Model {
        initial_contacts: contacts,
        ..resumed(model, &rows, step)
    };
    Ok((model, resume))
}

/// `model` resumed from the `checkpoint.bin` in `dir`, exactly.
fn resume_exact(model: Model, output: &OutputPlan, dir: &Path) -> Result<(Model, Resume)> {
    let path = dir.join(CHECKPOINT_FILE);
    let ck = Checkpoint::read(&path)?;
    check_checkpoint(&model, &ck).map_err(|(field, value, reason)| Error::SceneValue {
        file: path.display().to_string(),
        field,
        value,
        reason,
    })?;
    let stats_csv = dir.join("stats.csv");
    let header = stats_header(&output.stats);
    let stats_rows = rows_before(&stats_csv, &header, ck.step)?;
    let trace_rows = trace_rows(output, dir, ck.step)?;
    let mut text = header.clone();
    for r in &stats_rows {
        text.push('\n');
        text.push_str(r);
    }
    let table = StatsTable::parse(&text, &stats_csv)?;
    let discharge_history = match (table.column("time_s"), table.column("discharged_mass_kg")) {
        (Some(t), Some(m)) => t.into_iter().zip(m).collect(),
        _ => Vec::new(),
    };
    let mut rows: Vec<ParticleRow> = ck
        .particles
        .iter()
        .map(|p| ParticleRow {
            id: p.id,
            ptype: p.ptype,
            pos: compensated_position(p.pos, p.carry),
            vel: p.vel,
            quat: p.quat,
            angvel: p.angvel,
        })
        .collect();
    rows.sort_unstable_by_key(|r| r.id);
    let step = ck.step;
    let model = Model {
        checkpoint: Some(std::sync::Arc::new(ck)),
        ..resumed(model, &rows, step)
    };
    let resume = Resume {
        stats_rows,
        trace_rows,
        discharge_history,
    };
    Ok((model, resume))
}

/// The rows of `dir/trace.csv` before `step`, where the scene traces
/// particles and the run wrote the file.
fn trace_rows(output: &OutputPlan, dir: &Path, step: u64) -> Result<Vec<String>> {
    let path = dir.join("trace.csv");
    if output.trace.is_empty() || !path.is_file() {
        return Ok(Vec::new());
    }
    rows_before(&path, &format!("step,time_s,{PARTICLE_HEADER}"), step)
}

/// The rows of a statistics or trace file (whose first line must be
/// `header`) before `step`; a torn last line (a kill) is left out, and a
/// file that lacks rows the checkpoint had written is refused.
fn rows_before(path: &Path, header: &str, step: u64) -> Result<Vec<String>> {
    let syntax = |message: String| Error::SceneSyntax {
        file: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| syntax(format!("cannot read: {e}")))?;
    let mut lines = complete_lines(&text);
    if lines.next() != Some(header) {
        return Err(syntax(format!(
            "the first line must be this scene's header, {header}"
        )));
    }
    let mut rows = Vec::new();
    let mut reached = false;
    for (k, l) in lines.enumerate() {
        let s = l.split(',').next().and_then(|x| x.parse::<u64>().ok());
        match s {
            Some(s) if s < step => rows.push(l.to_string()),
            Some(_) => reached = true,
            None => return Err(syntax(format!("line {}: no step first: {l}", k + 2))),
        }
    }
    if !reached && step > 0 {
        return Err(syntax(format!(
            "its rows end before step {step}, where the checkpoint beside it was taken (a file from another run?)"
        )));
    }
    Ok(rows)
}

/// A checkpoint is of this scene: its particles, types, step and store.
fn check_checkpoint(
    model: &Model,
    ck: &Checkpoint,
) -> std::result::Result<(), (String, String, String)> {
    let bad = |f: &str, v: String, r: String| Err((f.to_string(), v, r));
    let n = model.particles.len();
    if ck.particles.len() != n {
        return bad(
            "particles",
            ck.particles.len().to_string(),
            format!("{} has {n}", model.source),
        );
    }
    if ck.dt != model.dt {
        return bad(
            "dt",
            format!("{:e}", ck.dt),
            format!(
                "{} steps by {:e} s: a resumed run keeps its step",
                model.source, model.dt
            ),
        );
    }
    if ck.step >= model.steps {
        return bad(
            "step",
            ck.step.to_string(),
            format!(
                "{} has {} steps: nothing left to run",
                model.source, model.steps
            ),
        );
    }
    if ck.step % model.checkpoint_period() != 0 {
        return bad(
            "step",
            ck.step.to_string(),
            format!(
                "not a multiple of the scene's sort_interval {}",
                model.sort_interval
            ),
        );
    }
    let slots = if model.flags.history {
        model.contact_slots
    } else {
        0
    };
    if ck.slots != slots {
        return bad(
            "contact slots",
            ck.slots.to_string(),
            format!("{} has {slots} per particle", model.source),
        );
    }
    let removes = model.discharge.is_some_and(|d| d.remove);
    let mut seen = vec![false; n];
    for p in &ck.particles {
        let Some(s) = seen.get_mut(p.id as usize).filter(|s| !**s) else {
            return bad(
                "id",
                p.id.to_string(),
                format!("ids must be 0..{n}, each once"),
            );
        };
        *s = true;
        let scene_type = model.particles[p.id as usize].ptype;
        let field = format!("particle {} type", p.id);
        if p.ptype & !REMOVED != scene_type {
            return bad(
                &field,
                p.ptype.to_string(),
                format!(
                    "it is of type {scene_type} in {}: not a run of this scene",
                    model.source
                ),
            );
        }
        if p.ptype & REMOVED != 0 && !removes {
            return bad(
                &field,
                p.ptype.to_string(),
                format!(
                    "particle {} was removed at a discharge plane, and {} removes none",
                    p.id, model.source
                ),
            );
        }
    }
    Ok(())
}

/// The contact store a checkpoint of a scene with tangential history
/// carries (`contacts.csv`), each record checked against the scene: a
/// resumed bed keeps the springs that hold it.
fn checkpoint_contacts(model: &Model, dir: &Path) -> Result<Vec<ContactRecord>> {
    let path = dir.join("contacts.csv");
    if !path.is_file() {
        return Err(Error::BadOption {
            option: "--resume".into(),
            value: dir.display().to_string(),
            reason: format!(
                "no contacts.csv there: {} has tangential history, and a checkpoint of it carries its \
                 contact store (a run without history, or a failed one, writes none)",
                model.source
            ),
        });
    }
    let records = read_contacts(&path)?;
    let n = model.particles.len() as u64;
    let items = (model.walls.len() + model.mesh_grid.triangles.len()) as u64;
    for (k, r) in records.iter().enumerate() {
        let p = r.history.partner;
        let partner_ok = if p & WALL_KEY != 0 {
            u64::from((p & !WALL_KEY) >> 8) < items
        } else {
            p != NO_PARTNER && u64::from(p) <= n
        };
        let field = |what: &str| format!("line {}: {what}", k + 2);
        let value = |field: String, value: String, reason: String| Error::SceneValue {
            file: path.display().to_string(),
            field,
            value,
            reason,
        };
        if u64::from(r.id) >= n {
            return Err(value(
                field("id"),
                r.id.to_string(),
                format!("{} has {n} particles", model.source),
            ));
        }
        if !partner_ok {
            return Err(value(
                field("partner"),
                p.to_string(),
                format!(
                    "names no particle (1..={n}) or wall feature of {}",
                    model.source
                ),
            ));
        }
    }
    Ok(records)
}

/// `model` from `step` on, in the state of `rows` (checked against it).
fn resumed(model: Model, rows: &[ParticleRow], step: u64) -> Model {
    let particles = rows
        .iter()
        .map(|row| ParticleInit {
            ptype: row.ptype,
            pos: row.pos,
            vel: row.vel,
            orientation: row.quat,
            angvel: row.angvel,
        })
        .collect();
    // Gates open inside `step()`, which the initial forces come before: a
    // gate due by now must be open already, or the resumed bed meets it.
    let mut mesh_grid = model.mesh_grid;
    mesh_grid.open_gates(step as f64 * model.dt);
    Model {
        particles,
        start_step: step,
        mesh_grid,
        ..model
    }
}

/// How far the last statistics row may lie from the same figures
/// recomputed from final.csv, relative to their size: f32 sums on the GPU
/// against f64 sums here, from values written to 10 digits, differ by about
/// 1e-7; a checkpoint one stats interval away differs by far more.
const SAME_STEP_TOLERANCE: f64 = 1e-5;

/// Checks that `final.csv` is the state of the last statistics row, which
/// names the step a resume starts at: its kinetic energies and centre of
/// mass, wherever the row has them, recomputed with the kernels' own
/// `particle_energy`. A checkpoint assembled by hand from two runs' files
/// (a newer final.csv, an older stats.csv) would otherwise resume under the
/// wrong step and time, as happened once to the million-prism packing.
fn check_same_step(
    model: &Model,
    rows: &[ParticleRow],
    header: &[String],
    last: &[f64],
    step: u64,
) -> std::result::Result<(), (String, String, String)> {
    let gravity = v3::<f64>(model.gravity);
    let (mut ke_trans, mut ke_rot, mut mass) = (0.0, 0.0, 0.0);
    let mut moment = [0.0f64; 3];
    // The centre of mass is compared on the scale of the distances involved.
    let mut extent = 0.0f64;
    for row in rows.iter().filter(|r| r.ptype & REMOVED == 0) {
        // Types were checked against the scene above.
        let Some(t) = model.types.get(row.ptype as usize) else {
            continue;
        };
        let [w, x, y, z] = row.quat;
        let e = particle_energy(
            v3::<f64>(row.pos),
            v3::<f64>(row.vel),
            Q::<f64>::from_wxyz(w, x, y, z),
            v3::<f64>(row.angvel),
            &t.to_kernel::<f64>(),
            gravity,
        );
        ke_trans += e.ke_trans;
        ke_rot += e.ke_rot;
        mass += t.mass;
        for (m, p) in moment.iter_mut().zip(row.pos) {
            *m += t.mass * p;
            extent = extent.max(p.abs());
        }
    }
    let com = |k: usize| if mass > 0.0 { moment[k] / mass } else { 0.0 };
    let checks = [
        ("ke_trans_J", ke_trans, ke_trans),
        ("ke_rot_J", ke_rot, ke_rot),
        ("com_x_m", com(0), extent),
        ("com_y_m", com(1), extent),
        ("com_z_m", com(2), extent),
    ];
    for (name, recomputed, scale) in checks {
        let Some(k) = header.iter().position(|h| h == name) else {
            continue;
        };
        let Some(&written) = last.get(k) else {
            continue;
        };
        if name.starts_with("com") && mass == 0.0 {
            continue;
        }
        let bound = SAME_STEP_TOLERANCE * scale.abs().max(written.abs());
        if !((written - recomputed).abs() <= bound) {
            return Err((
                format!("last row (step {step}): {name}"),
                format!("{written:.9e}"),
                format!(
                    "final.csv beside it gives {recomputed:.9e}: the two files are not of the same step \
                     (a checkpoint's final.csv and stats.csv must come from one run)"
                ),
            ));
        }
    }
    Ok(())
}
