//! `blaze study`: a scene run over a sweep of settings, each point measured
//! for cost (wall time, particle-steps/s) and accuracy against a reference:
//! the analytic solution for one free particle (free fall, with or without
//! quadratic drag), otherwise the same scene in f64 on the CPU at a tenth
//! of the smallest step swept. Each step swept is adjusted so that a whole
//! number of steps spans the scene's duration. Also the built-in studies whose charts the
//! README shows.
//!
//! Accuracy metric, by scene size: with at most 10 particles, the largest
//! final position error of any particle (m); otherwise the kinetic energy
//! curve's RMS error over 20 evenly spaced times, relative to its peak.
//! Every point also reports missed contacts: at the same 20 times, the
//! overlapping pairs a fresh search finds that the run's (possibly stale)
//! grid did not, as a fraction of them.

use std::path::Path;
use std::time::Instant;

use crate::engine::model::{Model, NeighbourList, Rebuild};
use crate::engine::sim::{build_backend, count_overlaps, Device, Precision};
use crate::error::{Error, Result};
use crate::io::output::write_atomic;
use crate::scene::{parse_scene, LoadOptions};

/// Samples of the kinetic energy curve.
const SAMPLES: usize = 20;

/// One varied setting.
#[derive(Clone, Debug, PartialEq)]
pub enum Setting {
    Dt(f64),
    Precision(Precision),
    SortInterval(u32),
    /// The neighbour list's skin (m; 0: none), rebuilt by displacement.
    Skin(f64),
}

/// Parses `name=v1,v2,...` from `--vary`.
pub fn parse_vary(arg: &str) -> Result<Vec<Setting>> {
    let bad = |reason: &str| Error::BadOption {
        option: "--vary".into(),
        value: arg.into(),
        reason: reason.into(),
    };
    let (name, values) = arg
        .split_once('=')
        .ok_or_else(|| bad("expected name=v1,v2,..."))?;
    values
        .split(',')
        .map(|v| match name {
            "dt" => v
                .parse::<f64>()
                .ok()
                .filter(|x| *x > 0.0 && x.is_finite())
                .map(Setting::Dt),
            "precision" => v.parse::<Precision>().ok().map(Setting::Precision),
            "sort_interval" => v
                .parse::<u32>()
                .ok()
                .filter(|x| *x > 0)
                .map(Setting::SortInterval),
            "skin" => v
                .parse::<f64>()
                .ok()
                .filter(|x| *x >= 0.0 && x.is_finite())
                .map(Setting::Skin),
            _ => None,
        })
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| {
            bad("names: dt (seconds > 0), precision (f32|f64), sort_interval (>= 1), skin (metres >= 0)")
        })
}

#[derive(Clone, Debug)]
pub struct StudyPoint {
    pub settings: Vec<Setting>,
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    pub error: f64,
    /// Overlapping pairs the run's grid missed, over those a fresh search
    /// finds, at the sample times.
    pub missed_contacts: f64,
    pub pareto: bool,
}

#[derive(Clone, Debug)]
pub struct StudyReport {
    pub metric: &'static str,
    /// What the error is measured against.
    pub reference: String,
    pub points: Vec<StudyPoint>,
}

/// What a run leaves for the accuracy metric.
struct Outcome {
    ke: Vec<f64>,
    pos: Vec<[f64; 3]>,
    wall_s: f64,
    missed_contacts: f64,
}

fn run_one(model: &Model, device: Device, precision: Precision, duration: f64) -> Result<Outcome> {
    let mut b = build_backend(model, device, precision)?;
    let steps = model.steps;
    let mut ke = Vec::with_capacity(SAMPLES);
    let mut next = 1;
    let (mut found, mut present) = (0u64, 0u64);
    let mut sampling = std::time::Duration::ZERO;
    let mut sample = |b: &mut dyn crate::backend::Backend, ke: &mut Vec<f64>| -> Result<()> {
        let t = Instant::now();
        let s = b.stats()?;
        ke.push(s.ke_trans + s.ke_rot);
        let fresh = count_overlaps(model, &b.snapshot()?);
        found += s.contacts.min(fresh);
        present += fresh;
        sampling += t.elapsed();
        Ok(())
    };
    let t0 = Instant::now();
    for k in 1..=steps {
        b.step()?;
        // Sample when the run passes each of the SAMPLES evenly spaced times.
        while next <= SAMPLES
            && k as f64 * model.dt >= duration * next as f64 / SAMPLES as f64 - 0.5 * model.dt
        {
            sample(b.as_mut(), &mut ke)?;
            next += 1;
        }
    }
    while ke.len() < SAMPLES {
        sample(b.as_mut(), &mut ke)?;
    }
    let wall_s = (t0.elapsed() - sampling).as_secs_f64();
    let pos = b.snapshot()?.iter().map(|r| r.pos).collect();
    let missed_contacts = if present > 0 {
        (present - found) as f64 / present as f64
    } else {
        0.0
    };
    Ok(Outcome {
        ke,
        pos,
        wall_s,
        missed_contacts,
    })
}

/// Final positions of a scene with one particle and no walls, in closed
/// form: free fall, with quadratic drag when the scene has it (from rest, or
/// with the initial velocity along gravity).
fn analytic_final_positions(model: &Model, duration: f64) -> Option<Vec<[f64; 3]>> {
    let [p] = model.particles.as_slice() else {
        return None;
    };
    if !model.walls.is_empty() {
        return None;
    }
    let g = model.gravity;
    let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let t = duration;
    if model.drag == 0.0 {
        return Some([0, 1, 2].map(|k| p.pos[k] + p.vel[k] * t + 0.5 * g[k] * t * t))
            .map(|x| vec![x]);
    }
    let v0 = (p.vel[0] * p.vel[0] + p.vel[1] * p.vel[1] + p.vel[2] * p.vel[2]).sqrt();
    if gn == 0.0 || v0 > 0.0 {
        return None;
    }
    let m = model.types.get(p.ptype as usize)?.mass;
    let (fall, _) = blaze_kernels::closed_form::free_fall_drag(m, gn, model.drag, t);
    Some(vec![[0, 1, 2].map(|k| p.pos[k] + g[k] / gn * fall)])
}

/// Runs every combination of `axes` (a cartesian product) on `device`.
pub fn run_study(model: &Model, axes: &[Vec<Setting>], device: Device) -> Result<StudyReport> {
    let duration = model.steps as f64 * model.dt;
    // The step is adjusted (by under half a step over the duration) so that
    // a whole number of steps ends every run at the same time.
    let with_dt = |m: Model, dt: f64| {
        let steps = (duration / dt).round().max(1.0) as u64;
        m.with_stepping(duration / steps as f64, steps)
    };
    let smallest = axes
        .iter()
        .flatten()
        .filter_map(|s| {
            if let Setting::Dt(d) = s {
                Some(*d)
            } else {
                None
            }
        })
        .fold(model.dt, f64::min);
    let few = model.n_particles() <= 10;
    let (reference, reference_text) = match analytic_final_positions(model, duration) {
        Some(pos) => (
            Outcome {
                ke: vec![],
                pos,
                wall_s: 0.0,
                missed_contacts: 0.0,
            },
            "the analytic solution".to_string(),
        ),
        None => {
            let r = run_one(
                &with_dt(model.clone(), smallest / 10.0)?,
                Device::Cpu,
                Precision::F64,
                duration,
            )?;
            (r, format!("f64 at dt = {:.1e} s", smallest / 10.0))
        }
    };
    let peak = reference.ke.iter().cloned().fold(0.0, f64::max).max(1e-300);

    let mut combos: Vec<Vec<Setting>> = vec![vec![]];
    for axis in axes {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                axis.iter()
                    .map(move |s| [c.clone(), vec![s.clone()]].concat())
            })
            .collect();
    }
    let mut points = Vec::new();
    for settings in combos {
        // Each point is a model of its own, built from the scene's.
        let mut m = model.clone();
        let mut precision = Precision::F32;
        for s in &settings {
            match s {
                Setting::Dt(d) => m = with_dt(m, *d)?,
                Setting::Precision(p) => precision = *p,
                Setting::SortInterval(k) => m = m.with_sort_interval(*k)?,
                Setting::Skin(x) => {
                    m = m.with_neighbours(NeighbourList {
                        skin: *x,
                        rebuild: Rebuild::Displacement,
                    })?
                }
            }
        }
        // Report the step actually taken.
        let settings: Vec<Setting> = settings
            .into_iter()
            .map(|s| {
                if let Setting::Dt(_) = s {
                    Setting::Dt(m.dt)
                } else {
                    s
                }
            })
            .collect();
        let device = if precision == Precision::F64 {
            Device::Cpu
        } else {
            device
        };
        let o = run_one(&m, device, precision, duration)?;
        let error = if few {
            o.pos
                .iter()
                .zip(&reference.pos)
                .map(|(a, b)| {
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                })
                .fold(0.0, f64::max)
        } else {
            let ss: f64 =
                o.ke.iter()
                    .zip(&reference.ke)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
            (ss / SAMPLES as f64).sqrt() / peak
        };
        points.push(StudyPoint {
            settings,
            wall_s: o.wall_s,
            particle_steps_per_s: m.n_particles() as f64 * m.steps as f64 / o.wall_s.max(1e-12),
            error,
            missed_contacts: o.missed_contacts,
            pareto: false,
        });
    }
    // Pareto front: no other point is both faster and more accurate.
    for i in 0..points.len() {
        let (w, e) = (points[i].wall_s, points[i].error);
        points[i].pareto = !points
            .iter()
            .enumerate()
            .any(|(j, p)| j != i && p.wall_s <= w && p.error <= e && (p.wall_s < w || p.error < e));
    }
    Ok(StudyReport {
        metric: if few {
            "max final position error (m)"
        } else {
            "KE curve RMS error / peak KE"
        },
        reference: reference_text,
        points,
    })
}

/// The built-in studies whose charts the README shows.
pub const BUILTINS: [&str; 5] = [
    "free-fall-drag",
    "impact",
    "packing",
    "sort-interval",
    "skin",
];

/// A built-in study: its scene and its sweep.
pub fn builtin(name: &str) -> Result<(Model, Vec<Vec<Setting>>)> {
    let load = |text: &str, what: &str| parse_scene(text, what, &LoadOptions::default());
    let dts = |v: &[f64]| v.iter().map(|d| Setting::Dt(*d)).collect::<Vec<_>>();
    let both = vec![
        Setting::Precision(Precision::F32),
        Setting::Precision(Precision::F64),
    ];
    // 10,000 beads falling into a box and colliding, 0.15 s: the first
    // layer lands at 0.047 s.
    let packing = || {
        let text = crate::tools::bench::packing_scene(10_000)
            .replace("steps = 1000000", "duration = 0.15");
        load(&text, "packing-10000")
    };
    match name {
        "free-fall-drag" => Ok((
            load(
                include_str!("../../../scenes/free-fall-drag.toml"),
                "scenes/free-fall-drag.toml",
            )?,
            vec![dts(&[1e-2, 3e-3, 1e-3, 3e-4, 1e-4]), both],
        )),
        "impact" => Ok((
            load(
                include_str!("../../../scenes/impact.toml"),
                "scenes/impact.toml",
            )?,
            vec![dts(&[1e-4, 3e-5, 1e-5, 3e-6, 1e-6]), both],
        )),
        "packing" => {
            let m = packing()?;
            let c = m.dt_critical;
            Ok((m, vec![dts(&[0.4 * c, 0.2 * c, 0.1 * c, 0.05 * c]), both]))
        }
        "sort-interval" => Ok((
            packing()?,
            vec![[1, 2, 4, 8, 16]
                .iter()
                .map(|k| Setting::SortInterval(*k))
                .collect()],
        )),
        // Skins of 0 to 0.8 bead radii, in f32 and f64: each must miss no
        // contact (in f32 the fresh search, in f64, differs from the run
        // on a few pairs at the touching distance, with or without a
        // list); the wall time tells which to take.
        "skin" => Ok((
            packing()?,
            vec![
                [0.0, 0.05, 0.1, 0.2, 0.4, 0.8]
                    .iter()
                    .map(|k| Setting::Skin(k * crate::tools::bench::BENCH_RADIUS))
                    .collect(),
                both,
            ],
        )),
        _ => Err(Error::BadOption {
            option: "--builtin".into(),
            value: name.into(),
            reason: format!("built-in studies: {}, all", BUILTINS.join(", ")),
        }),
    }
}

/// A setting's CSV column name and value.
pub fn setting_text(s: &Setting) -> (String, String) {
    match s {
        Setting::Dt(d) => ("dt_s".into(), format!("{d:.3e}")),
        Setting::Precision(p) => (
            "precision".into(),
            if *p == Precision::F64 {
                "f64".into()
            } else {
                "f32".into()
            },
        ),
        Setting::SortInterval(k) => ("sort_interval".into(), k.to_string()),
        Setting::Skin(x) => ("skin_m".into(), format!("{x:.3e}")),
    }
}

/// Writes `study.csv` and `study.svg` (error against wall time, log-log,
/// the Pareto front joined) into `dir`.
pub fn write_report(r: &StudyReport, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut csv = String::new();
    if let Some(first) = r.points.first() {
        let names: Vec<String> = first.settings.iter().map(|s| setting_text(s).0).collect();
        csv.push_str(&format!(
            "{},wall_s,particle_steps_per_s,error,missed_contacts,pareto\n",
            names.join(",")
        ));
    }
    for p in &r.points {
        let vals: Vec<String> = p.settings.iter().map(|s| setting_text(s).1).collect();
        csv.push_str(&format!(
            "{},{:.6e},{:.6e},{:.6e},{:.6e},{}\n",
            vals.join(","),
            p.wall_s,
            p.particle_steps_per_s,
            p.error,
            p.missed_contacts,
            p.pareto
        ));
    }
    write_atomic(&dir.join("study.csv"), csv.as_bytes())?;
    let svg =
        chart_svg(r).map_err(|e| Error::Backend(format!("cannot draw the study chart: {e}")))?;
    write_atomic(&dir.join("study.svg"), svg.as_bytes())
}

fn chart_svg(r: &StudyReport) -> std::result::Result<String, Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    crate::io::plot::font_ready();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let pos = |f: fn(&StudyPoint) -> f64| {
            r.points
                .iter()
                .map(f)
                .filter(|v| *v > 0.0)
                .collect::<Vec<_>>()
        };
        let (ws, es) = (pos(|p| p.wall_s), pos(|p| p.error));
        let lim = |v: &[f64]| {
            let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = v.iter().cloned().fold(0.0, f64::max);
            if lo.is_finite() && hi > 0.0 {
                (lo / 2.0, hi * 2.0)
            } else {
                (1e-6, 1.0)
            }
        };
        let ((x0, x1), (y0, y1)) = (lim(&ws), lim(&es));
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("error against cost (reference: {})", r.reference),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("wall time (s)")
            .y_desc(r.metric)
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .x_labels(6)
            .y_labels(6)
            .light_line_style(WHITE)
            .draw()?;
        let pts: Vec<(f64, f64)> = r
            .points
            .iter()
            .filter(|p| p.wall_s > 0.0 && p.error > 0.0)
            .map(|p| (p.wall_s, p.error))
            .collect();
        chart.draw_series(
            pts.iter()
                .map(|&(x, y)| Circle::new((x, y), 4, BLUE.filled())),
        )?;
        let mut front: Vec<(f64, f64)> = r
            .points
            .iter()
            .filter(|p| p.pareto && p.wall_s > 0.0 && p.error > 0.0)
            .map(|p| (p.wall_s, p.error))
            .collect();
        front.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
        chart
            .draw_series(LineSeries::new(front.clone(), RED.stroke_width(2)))?
            .label("Pareto front");
        chart.draw_series(
            front
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 6, RED.stroke_width(2))),
        )?;
        for p in r.points.iter().filter(|p| p.wall_s > 0.0 && p.error > 0.0) {
            let label: Vec<String> = p.settings.iter().map(|s| setting_text(s).1).collect();
            chart.draw_series(std::iter::once(Text::new(
                label.join(" "),
                (p.wall_s, p.error),
                ("sans-serif", 11),
            )))?;
        }
        root.present()?;
    }
    Ok(svg)
}
