//! The `blaze` command line: run a scene, validate the physics, benchmark.
//! Exit codes: 0 success, 1 a failed check or a runtime failure, 2 bad input
//! (scene file or option).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use blaze_host::backend::PhaseTimes;
use blaze_host::engine::model::NarrowPhase;
use blaze_host::engine::run::{run_model_observed, NoObserver, Observer, RunOptions};
use blaze_host::engine::sim::{Device, Precision};
use blaze_host::scene::{load_scene, LoadOptions, Scene};
use blaze_host::tools::bench::{
    default_steps, run_ablations, run_bench, BenchLaw, BenchResult, BenchShape, BenchSpec, Packing,
};
use blaze_host::tools::validate::{run_case, CASES};
use clap::{Parser, Subcommand};

mod ptx {
    include!(concat!(env!("OUT_DIR"), "/ptx_table.rs"));
}

#[derive(Parser)]
#[command(
    name = "blaze",
    version,
    about = "Discrete element method for granular media"
)]
struct Cli {
    /// Worker threads of the CPU backend (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene file and write stats.csv, final.csv and scene.toml to DIR.
    Run {
        scene: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// cpu, gpu or auto.
        #[arg(long, default_value = "auto")]
        device: String,
        /// f32 (production) or f64 (reference).
        #[arg(long, default_value = "f32")]
        precision: String,
        /// Particle ids to trace into trace.csv, comma-separated.
        #[arg(long, value_delimiter = ',')]
        trace: Vec<u64>,
        /// Accept a time step above the critical bound.
        #[arg(long)]
        force_dt: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Polyhedron narrow phase on the GPU: flat, dynamic (device-side
        /// launches), split (the same stages launched from the host) or
        /// auto; overrides the scene's simulation.narrow_phase.
        #[arg(long)]
        narrow_phase: Option<String>,
        /// Carry on from the run of this scene in DIR (its final.csv and
        /// stats.csv), so a long run can be done in pieces.
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// Stop at this simulated time (s); final.csv is then a checkpoint
        /// that --resume carries on from.
        #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
        until: Option<f64>,
        /// Stop cleanly at the first step after this much wall time (s),
        /// with a statistics row there, leaving a final.csv that --resume
        /// carries on from (for batch jobs with a time limit).
        #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
        wall_limit: Option<f64>,
        /// Write into a --out that already holds files (an earlier run's),
        /// replacing those of the same names.
        #[arg(long)]
        overwrite: bool,
        /// Serve a live 3D view of the run to a browser, with controls
        /// (pause, step, gates, gravity, snapshots) logged in steering.log.
        #[arg(long)]
        view: bool,
        /// The view's port (0: any free port).
        #[arg(long, default_value_t = 8080)]
        port: u16,
        /// The view listens on all interfaces; its URL then carries a
        /// random token.
        #[arg(long)]
        public: bool,
    },
    /// Show the embedded PTX targets, the CUDA driver and the devices.
    Info,
    /// Check a scene file without running it.
    Check {
        scene: PathBuf,
        #[arg(long)]
        force_dt: bool,
        /// The precision the run will use (its positions' extent and
        /// memory are checked in it).
        #[arg(long, default_value = "f32")]
        precision: String,
    },
    /// Run the verification cases and print a table.
    Validate {
        /// Run only this case.
        #[arg(long)]
        case: Option<String>,
        #[arg(long, default_value = "cpu")]
        device: String,
    },
    /// Run a scene over a sweep and chart accuracy against cost.
    Study {
        /// The scene (or --builtin).
        #[arg(required_unless_present = "builtin")]
        scene: Option<PathBuf>,
        /// A setting and its values, e.g. dt=1e-4,5e-5 (repeatable;
        /// dt, precision, sort_interval, skin).
        #[arg(long, required_unless_present = "builtin")]
        vary: Vec<String>,
        /// A built-in study (free-fall-drag, impact, packing,
        /// sort-interval, skin) or all; each writes into OUT/NAME.
        #[arg(long, conflicts_with_all = ["scene", "vary"])]
        builtin: Option<String>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "cpu")]
        device: String,
        #[arg(long)]
        force_dt: bool,
    },
    /// Measure the largest stable time step against the damping ratio.
    Stability {
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw a snapshot (final.csv) as a PNG: spheres and polyhedra as their
    /// real shapes, mesh walls as wireframe.
    Render {
        snapshot: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// The scene (default: scene.toml beside the snapshot).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// type, speed or layer.
        #[arg(long)]
        color: Option<String>,
        /// Camera position x,y,z (m).
        #[arg(
            long,
            value_delimiter = ',',
            num_args = 3,
            allow_negative_numbers = true
        )]
        eye: Option<Vec<f64>>,
        /// Point looked at x,y,z (m).
        #[arg(
            long,
            value_delimiter = ',',
            num_args = 3,
            allow_negative_numbers = true
        )]
        look_at: Option<Vec<f64>>,
        /// Vertical field of view (degrees).
        #[arg(long)]
        fov: Option<f64>,
        #[arg(long)]
        width: Option<u32>,
        #[arg(long)]
        height: Option<u32>,
    },
    /// Run SCENE.toml with its live 3D view in a browser (outputs in a new
    /// temporary directory), or show a finished run's last state (a run's
    /// directory: its final.csv with its scene.toml).
    View {
        path: PathBuf,
        /// cpu, gpu or auto, for a scene.
        #[arg(long, default_value = "auto")]
        device: String,
        /// Port (0: any free port).
        #[arg(long, default_value_t = 8080)]
        port: u16,
        /// Listen on all interfaces; the URL then carries a random token.
        #[arg(long)]
        public: bool,
    },
    /// Plot a stats.csv: kinetic energy, discharged mass and flow rate
    /// against time (SVG, and PNG where a font is found).
    Plot {
        stats: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Benchmark the sphere gravity packing.
    Bench {
        /// Particle counts, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = vec![10_000usize, 100_000])]
        n: Vec<usize>,
        /// Timed steps per size (default: about 2e7 particle-steps).
        #[arg(long)]
        steps: Option<u64>,
        /// Untimed steps before timing.
        #[arg(long, default_value_t = 5)]
        warmup: u64,
        #[arg(long, default_value = "auto")]
        device: String,
        #[arg(long, default_value = "f32")]
        precision: String,
        /// Also write the results as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Particle shape: sphere, polyhedron (the paper's 8-face prism),
        /// pebble16 or pebble32 (16 and 32 triangular faces).
        #[arg(long, default_value = "sphere")]
        shape: String,
        /// Start: loose (a colliding fall) or dense (a bed at rest).
        #[arg(long, default_value = "loose")]
        packing: String,
        /// Polyhedron narrow phase on the GPU: flat, dynamic, split or auto.
        #[arg(long, default_value = "auto")]
        narrow_phase: String,
        /// Also run the paper's ablations on the GPU: sorted vs unsorted
        /// state, structure-of-arrays vs array-of-structures.
        #[arg(long)]
        ablations: bool,
        /// Tangential law: viscous (eq. 3, no memory), history (a
        /// tangential spring, the contact store) or rolling (history and
        /// the cdt rolling torque).
        #[arg(long, default_value = "viscous")]
        tangential: String,
        /// A neighbour list with this skin, in particle radii (0: none);
        /// the grid and the rows are rebuilt once a particle has moved
        /// 0.45 of it. Prints the steps per rebuild.
        #[arg(long, default_value_t = 0.0)]
        skin: f64,
        /// Where contacts of spheres begin and end: in_step (the window,
        /// the scene default) or at_step (the paper's law; the sphere
        /// passes compiled without near contacts).
        #[arg(long, default_value = "in_step")]
        contact_onset: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    blaze_host::backend::cuda::register_ptx(ptx::PTX, ptx::PTX_DYNAMIC);
    exit_3_on_panic();
    // The hook's own test (tests/cli.rs) needs a panic to catch.
    if std::env::var_os("BLAZE_TEST_PANIC").is_some() {
        panic!("BLAZE_TEST_PANIC is set");
    }
    if cli.threads == Some(0) {
        // rayon would take 0 as "all cores", which is not what was asked.
        eprintln!("error: --threads 0: a run needs at least one thread");
        return ExitCode::from(2);
    }
    if let Some(t) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
        {
            eprintln!("error: --threads {t}: {e}");
            return ExitCode::from(2);
        }
    }
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(e) => {
            let input = e
                .downcast_ref::<blaze_host::Error>()
                .is_some_and(|e| e.is_input_error());
            eprintln!("error: {}", message(&e));
            ExitCode::from(if input { 2 } else { 1 })
        }
    }
}

/// An error and its causes on one line, each cause once: most of ours
/// already name their source (`cannot write DIR: Permission denied`), and
/// anyhow's `{:#}` would repeat it.
fn message(e: &anyhow::Error) -> String {
    let mut m = String::new();
    for cause in e.chain().map(|c| c.to_string()) {
        if !m.contains(&cause) {
            if !m.is_empty() {
                m.push_str(": ");
            }
            m.push_str(&cause);
        }
    }
    m
}

/// Anything left that panics (a bug: input errors are errors, not
/// panics) ends the process with one line and exit code 3, on whichever
/// thread it happens, instead of a backtrace and code 101 (the backtrace
/// follows where RUST_BACKTRACE asks for it).
fn exit_3_on_panic() {
    std::panic::set_hook(Box::new(|info| {
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into());
        // A reader that closed the pipe (`blaze check X | head -1`) is not
        // a bug: end quietly, as a process killed by SIGPIPE would.
        if what.contains("Broken pipe") {
            std::process::exit(141);
        }
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!(
            "error: internal error, a bug in blaze (please report it with the scene): {what}{at}"
        );
        let trace = std::backtrace::Backtrace::capture();
        if trace.status() == std::backtrace::BacktraceStatus::Captured {
            eprintln!("{trace}");
        }
        std::process::exit(3);
    }));
}

fn dispatch(cmd: Command) -> anyhow::Result<ExitCode> {
    match cmd {
        Command::Run {
            scene,
            out,
            device,
            precision,
            trace,
            force_dt,
            quiet,
            narrow_phase,
            resume,
            until,
            wall_limit,
            overwrite,
            view,
            port,
            public,
        } => {
            check_out_dir(&out, overwrite)?;
            let device: Device = device.parse()?;
            let precision: Precision = precision.parse()?;
            let narrow = narrow_phase
                .as_deref()
                .map(parse_narrow_phase)
                .transpose()?;
            let wall_limit = wall_limit
                .map(|w| match std::time::Duration::try_from_secs_f64(w) {
                    Ok(d) if w > 0.0 => Ok(d),
                    _ => Err(blaze_host::Error::BadOption {
                        option: "--wall-limit".into(),
                        value: w.to_string(),
                        reason: "must be a wall time in seconds above 0".into(),
                    }),
                })
                .transpose()?;
            let Scene { model, output } = Scene::load(&scene, &LoadOptions { force_dt, trace })?;
            let model = match narrow {
                Some(p) => model.with_narrow_phase(p)?,
                None => model,
            };
            let (model, resume) = match &resume {
                Some(dir) => {
                    // Only when both exist: two missing paths are not one.
                    let same = matches!(
                        (dir.canonicalize(), out.canonicalize()),
                        (Ok(a), Ok(b)) if a == b
                    );
                    if same {
                        return Err(blaze_host::Error::BadOption {
                            option: "--resume".into(),
                            value: dir.display().to_string(),
                            reason: "the same directory as --out; write the next piece elsewhere"
                                .into(),
                        }
                        .into());
                    }
                    let (model, r) = blaze_host::engine::restart::resume(model, &output, dir)?;
                    (model, Some(r))
                }
                None => (model, None),
            };
            let model = match until {
                Some(t) => blaze_host::engine::restart::stop_at(model, t)?,
                None => model,
            };
            if model.start_step > 0 {
                eprintln!(
                    "resuming at step {} (t = {:.6} s)",
                    model.start_step,
                    model.start_step as f64 * model.dt
                );
            }
            eprintln!(
                "{}: {} particles, {} steps of {:.3e} s (critical {:.3e} s), grid cell {:.3e} m",
                model.name,
                model.n_particles(),
                model.steps,
                model.dt,
                model.dt_critical,
                model.cell_size
            );
            if let Some(note) = size_ratio_note(&model) {
                eprintln!("{note}");
            }
            let bar = if quiet || !std::io::stderr().is_terminal() {
                indicatif::ProgressBar::hidden()
            } else {
                let b = indicatif::ProgressBar::new(model.steps);
                b.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{bar:40} {pos}/{len} steps  {msg}  eta {eta}",
                    )
                    .context("progress template")?,
                );
                b
            };
            let opts = RunOptions {
                out_dir: out.clone(),
                device,
                precision,
                resume,
                wall_limit,
            };
            // Without a terminal (a log, a batch job) the bar is hidden, so a
            // plain line every half minute says how far a long run got.
            // Each line gives the rate since the last line as well as the
            // average since the start: a bed that forms slows a run several
            // fold, and the average lags far behind (it read 43 steps/s in
            // the million-prism packing where the bed ran at 15).
            let plain = !quiet && !std::io::stderr().is_terminal();
            let mut last_line = (std::time::Instant::now(), model.start_step);
            let n = model.n_particles() as f64;
            let mut live = match view {
                true => Some(live_view(&model, port, public)?),
                false => None,
            };
            let mut none = NoObserver;
            let observer: &mut dyn Observer = match live.as_mut() {
                Some(l) => l,
                None => &mut none,
            };
            let summary = run_model_observed(
                &model,
                &output,
                &opts,
                &mut |p| {
                    bar.set_position(p.steps_done);
                    bar.set_message(format!("{:.3e} particle-steps/s", p.particle_steps_per_s));
                    let since = last_line.0.elapsed().as_secs_f64();
                    if plain && since >= 30.0 {
                        let steps_per_s = p.steps_done.saturating_sub(last_line.1) as f64 / since;
                        last_line = (std::time::Instant::now(), p.steps_done);
                        eprintln!(
                        "step {}/{} (t = {:.4} s): {:.1} steps/s, {:.3e} particle-steps/s over the last {:.0} s; {:.3e} since the start",
                        p.steps_done,
                        p.steps_total,
                        p.steps_done as f64 * model.dt,
                        steps_per_s,
                        steps_per_s * n,
                        since,
                        p.particle_steps_per_s
                    );
                    }
                },
                observer,
            )?;
            bar.finish_and_clear();
            for w in &summary.warnings {
                eprintln!("warning: {w}");
            }
            eprintln!(
                "done: {} steps in {:.2} s on {}, {:.3e} particle-steps/s; outputs in {}",
                summary.steps,
                summary.wall_time.as_secs_f64(),
                summary.backend,
                summary.particle_steps_per_s,
                out.display()
            );
            if let Some((frames, run, device)) = live.as_ref().map(|l| l.frames_built()) {
                let wall = summary.wall_time.as_secs_f64().max(f64::MIN_POSITIVE);
                let each = |d: std::time::Duration| 1e3 * d.as_secs_f64() / frames.max(1) as f64;
                eprintln!(
                    "view: {frames} frames built in {:.3} s ({:.2} ms each on the run's thread, {:.2} ms on the device's stream; {:.1} % of the run's wall time)",
                    (run + device).as_secs_f64(),
                    each(run),
                    each(device),
                    100.0 * (run + device).as_secs_f64() / wall
                );
            }
            if summary.checkpoints > 0 {
                eprintln!(
                    "checkpoints: {} written in {:.2} s ({}/checkpoint.bin)",
                    summary.checkpoints,
                    summary.checkpoint_time.as_secs_f64(),
                    out.display()
                );
            }
            if summary.last_step < model.steps {
                eprintln!(
                    "stopped by --wall-limit at step {} of {} (t = {:.6} s); \
                     carry on with --resume {}",
                    summary.last_step,
                    model.steps,
                    summary.last_step as f64 * model.dt,
                    out.display()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Render {
            snapshot,
            out,
            scene,
            color,
            eye,
            look_at,
            fov,
            width,
            height,
        } => {
            let scene = scene.unwrap_or_else(|| snapshot.with_file_name("scene.toml"));
            let Scene { model, output } = Scene::load(
                &scene,
                &LoadOptions {
                    force_dt: true,
                    trace: vec![],
                },
            )
            .with_context(|| format!("the scene for {} (pass --scene)", snapshot.display()))?;
            let rows = blaze_host::io::output::read_particles(&snapshot)?;
            let mut spec = output.render;
            if let Some(c) = color {
                spec.color = c.parse().map_err(|reason| blaze_host::Error::BadOption {
                    option: "--color".into(),
                    value: c.clone(),
                    reason,
                })?;
            }
            let three = |v: Vec<f64>| [v[0], v[1], v[2]];
            if let Some(e) = eye {
                spec.eye = three(e);
            }
            if let Some(l) = look_at {
                spec.look_at = three(l);
            }
            if let Some(f) = fov {
                spec.fov = f;
            }
            if let Some(w) = width {
                spec.width = w;
            }
            if let Some(h) = height {
                spec.height = h;
            }
            let img = blaze_host::io::render::render(&model, &rows, &spec, None)?;
            blaze_host::io::render::write_png(&img, &out)?;
            println!(
                "wrote {} ({} x {}, {} particles)",
                out.display(),
                img.width,
                img.height,
                rows.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::View {
            path,
            device,
            port,
            public,
        } if !path.is_dir() => dispatch(Command::Run {
            out: view_out_dir(&path)?,
            scene: path,
            device,
            precision: "f32".into(),
            trace: Vec::new(),
            force_dt: false,
            quiet: false,
            narrow_phase: None,
            resume: None,
            until: None,
            wall_limit: None,
            overwrite: false,
            view: true,
            port,
            public,
        }),
        Command::View {
            path, port, public, ..
        } => view_replay(&path, port, public),
        Command::Plot { stats, out } => {
            for p in blaze_host::io::plot::plot_stats(&stats, &out)? {
                println!("wrote {}", p.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Study {
            scene,
            vary,
            builtin,
            out,
            device,
            force_dt,
        } => {
            use blaze_host::tools::study;
            let device: Device = device.parse()?;
            let mut jobs = Vec::new();
            match (builtin, scene) {
                (Some(b), _) => {
                    let names: Vec<&str> = if b == "all" {
                        study::BUILTINS.to_vec()
                    } else {
                        vec![b.as_str()]
                    };
                    for name in names {
                        let (model, axes) = study::builtin(name)?;
                        jobs.push((model, axes, out.join(name)));
                    }
                }
                (None, Some(scene)) => {
                    let model = load_scene(
                        &scene,
                        &LoadOptions {
                            force_dt,
                            trace: vec![],
                        },
                    )?;
                    let axes = vary
                        .iter()
                        .map(|v| study::parse_vary(v))
                        .collect::<Result<Vec<_>, _>>()?;
                    jobs.push((model, axes, out.clone()));
                }
                (None, None) => unreachable!("clap requires a scene or --builtin"),
            }
            for (model, axes, dir) in jobs {
                let report = study::run_study(&model, &axes, device)?;
                study::write_report(&report, &dir)?;
                println!(
                    "{}: {} against {}",
                    model.name, report.metric, report.reference
                );
                println!(
                    "{:>36} {:>10} {:>12} {:>12} {:>8}  pareto",
                    "settings", "wall s", "p-steps/s", "error", "missed"
                );
                for p in &report.points {
                    let s: Vec<String> = p
                        .settings
                        .iter()
                        .map(|s| {
                            let (k, v) = study::setting_text(s);
                            format!("{k}={v}")
                        })
                        .collect();
                    println!(
                        "{:>36} {:>10.3e} {:>12.3e} {:>12.3e} {:>8.2e}  {}",
                        s.join(" "),
                        p.wall_s,
                        p.particle_steps_per_s,
                        p.error,
                        p.missed_contacts,
                        if p.pareto { "*" } else { "" }
                    );
                }
                println!(
                    "wrote {} and {}",
                    dir.join("study.csv").display(),
                    dir.join("study.svg").display()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Stability { out } => {
            let zetas: Vec<f64> = (0..10).map(|k| k as f64 * 0.1).collect();
            let map = blaze_host::tools::stability::stability_map(&zetas)?;
            blaze_host::tools::stability::write_map(&map, &out)?;
            println!("{:>6} {:>10} {:>10}", "zeta", "measured", "theory");
            for p in &map {
                println!("{:>6.2} {:>10.4} {:>10.4}", p.zeta, p.measured, p.theory);
            }
            println!(
                "(dt / 2 sqrt(m/k)); wrote {}",
                out.join("stability.svg").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Info => {
            println!("blaze {}", env!("CARGO_PKG_VERSION"));
            let targets: Vec<String> = ptx::PTX.iter().map(|(cc, _)| format!("sm_{cc}")).collect();
            println!(
                "PTX targets: {} (built by: {})",
                targets.join(", "),
                ptx::PTX_SOURCE
            );
            println!("CPU threads: {}", rayon::current_num_threads());
            match blaze_host::backend::cuda::devices() {
                Err(e) => println!("CUDA: {e}; runs use the CPU backend"),
                Ok((version, devs)) => {
                    println!("CUDA driver: {}.{}", version / 1000, (version % 1000) / 10);
                    if devs.is_empty() {
                        println!("CUDA devices: none");
                    }
                    for d in devs {
                        let (ma, mi) = d.compute_capability;
                        let cc = (ma * 10 + mi) as u32;
                        let pick = blaze_host::backend::cuda::select_ptx(ptx::PTX, cc)
                            .map(|(t, _)| format!("sm_{t}"))
                            .unwrap_or_else(|| "none (too old)".into());
                        println!(
                            "device {}: {}, compute capability {ma}.{mi}, {:.1} GiB, PTX used: {pick}",
                            d.ordinal,
                            d.name,
                            d.total_mem as f64 / (1u64 << 30) as f64
                        );
                    }
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Check {
            scene,
            force_dt,
            precision,
        } => {
            let precision: Precision = precision.parse()?;
            let model = load_scene(
                &scene,
                &LoadOptions {
                    force_dt,
                    trace: vec![],
                },
            )?;
            blaze_host::scene::derived::check_run(&model, Device::Cpu, precision)?;
            blaze_host::engine::sim::check_initial_overlaps(&model)?;
            if let Some(note) = size_ratio_note(&model) {
                println!("{note}");
            }
            println!(
                "{}: ok: {} particles of {} types, {} wall planes, {} mesh walls ({} triangles), dt {:.4e} s ({:.1}% of critical), {} steps",
                scene.display(),
                model.n_particles(),
                model.types.len(),
                model.walls.len(),
                model.meshes.len(),
                model.mesh_grid.triangles.len(),
                model.dt,
                100.0 * model.dt / model.dt_critical,
                model.steps
            );
            for law in model.describe_laws() {
                println!("  contact {law}");
            }
            println!(
                "  contact onset: {}",
                if model.flags.at_step {
                    "at steps (simulation.contact_onset = \"at_step\": eq. 2 at each step, no near contacts)"
                } else {
                    "inside steps (the law's mean over the part of a step a sphere contact touches)"
                }
            );
            println!("  memory: {}", memory_words(&model, precision));
            if model.lists() {
                let r_min = model
                    .types
                    .iter()
                    .map(|t| t.radius)
                    .fold(f64::INFINITY, f64::min);
                println!(
                    "  neighbour list: skin {:.3e} m ({:.2} of the smallest radius), rebuilt by {}, \
                     grid cell {:.3e} m (the CPU backend only, so far)",
                    model.neighbours.skin,
                    model.neighbours.skin / r_min,
                    model.neighbours.rebuild.name(),
                    model.cell_size
                );
            }
            if model.flags.history {
                println!(
                    "  contact store: {} slots per particle ({:.1} MB)",
                    model.contact_slots,
                    (2 * 32 * model.contact_slots as usize * model.n_particles()) as f64 / 1e6
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Validate { case, device } => {
            let device: Device = device.parse()?;
            let cases: Vec<&str> = match &case {
                Some(c) => vec![c.as_str()],
                None => CASES.to_vec(),
            };
            println!(
                "{:<22} {:<38} {:>14} {:>14} {:>10} {:>14}  result",
                "case", "quantity", "measured", "expected", "rel.err", "bound"
            );
            let mut failed = 0;
            for c in cases {
                for check in run_case(c, device)? {
                    let pass = check.pass();
                    failed += usize::from(!pass);
                    println!(
                        "{:<22} {:<38} {:>14.6e} {:>14.6e} {:>10.2e} {:>14}  {}",
                        check.case,
                        check.quantity,
                        check.measured,
                        check.expected,
                        check.rel_err(),
                        check.bound_text(),
                        if pass { "pass" } else { "FAIL" }
                    );
                }
            }
            if failed > 0 {
                println!("{failed} check(s) failed");
                Ok(ExitCode::from(1))
            } else {
                println!("all checks passed");
                Ok(ExitCode::SUCCESS)
            }
        }
        Command::Bench {
            n,
            steps,
            warmup,
            device,
            precision,
            json,
            ablations,
            shape,
            packing,
            narrow_phase,
            tangential,
            skin,
            contact_onset,
        } => {
            let device: Device = device.parse()?;
            let at_step = match contact_onset.as_str() {
                "in_step" => false,
                "at_step" => true,
                _ => anyhow::bail!(blaze_host::Error::BadOption {
                    option: "--contact-onset".into(),
                    value: contact_onset,
                    reason: "must be in_step or at_step".into()
                }),
            };
            if !(skin.is_finite() && skin >= 0.0) {
                anyhow::bail!(blaze_host::Error::BadOption {
                    option: "--skin".into(),
                    value: skin.to_string(),
                    reason: "must be a finite number of radii, 0 or more".into()
                })
            }
            let Some(law) = BenchLaw::parse(&tangential) else {
                anyhow::bail!(blaze_host::Error::BadOption {
                    option: "--tangential".into(),
                    value: tangential,
                    reason: "must be viscous, history or rolling".into()
                })
            };
            let Some(shape) = BenchShape::parse(&shape) else {
                anyhow::bail!(blaze_host::Error::BadOption {
                    option: "--shape".into(),
                    value: shape,
                    reason: "must be sphere, polyhedron, pebble16 or pebble32".into()
                })
            };
            let Some(packing) = Packing::parse(&packing) else {
                anyhow::bail!(blaze_host::Error::BadOption {
                    option: "--packing".into(),
                    value: packing,
                    reason: "must be loose or dense".into()
                })
            };
            let narrow_phase = parse_narrow_phase(&narrow_phase)?;
            let precision: Precision = precision.parse()?;
            let mut results = Vec::new();
            println!(
                "{:<44} {:>7} {:>9} {:>6} {:>9} {:>9} {:>12} {:>6}  {:>5} {:>7} {:>5} {:>9}",
                "scene",
                "narrow",
                "N",
                "steps",
                "wall s",
                "steps/s",
                "p-steps/s",
                "z",
                "sort",
                "contact",
                "world",
                "integrate"
            );
            let mut last_device = String::new();
            for &size in &n {
                if size == 0 {
                    anyhow::bail!(blaze_host::Error::BadOption {
                        option: "--n".into(),
                        value: "0".into(),
                        reason: "sizes must be at least 1".into()
                    });
                }
                let r = run_bench(&BenchSpec {
                    n: size,
                    steps: steps.unwrap_or_else(|| default_steps(size)),
                    warmup,
                    device,
                    precision,
                    shape,
                    packing,
                    narrow_phase,
                    law,
                    skin_radii: skin,
                    at_step,
                })?;
                if r.device != last_device {
                    println!("device: {}", r.device);
                    last_device = r.device.clone();
                }
                let sh = shares(&r.phases);
                println!(
                    "{:<44} {:>7} {:>9} {:>6} {:>9.3} {:>9.2} {:>12.3e} {:>6.2}  {:>4.0}% {:>6.0}% {:>4.0}% {:>8.0}%",
                    r.scene,
                    r.narrow_phase,
                    r.n,
                    r.steps,
                    r.wall_s,
                    r.steps_per_s,
                    r.particle_steps_per_s,
                    r.coordination,
                    sh[0],
                    sh[1],
                    sh[2],
                    sh[3]
                );
                if skin > 0.0 {
                    println!(
                        "  {} rebuilds in {} steps ({:.1} steps per rebuild)",
                        r.phases.rebuilds,
                        r.steps,
                        r.steps as f64 / r.phases.rebuilds.max(1) as f64
                    );
                }
                results.push(r);
            }
            let mut abl = Vec::new();
            if ablations {
                println!();
                println!(
                    "{:<26} {:>9} {:>14} {:>12} {:>14} {:>12} {:>7}",
                    "ablation", "N", "baseline", "ms/step", "variant", "ms/step", "ratio"
                );
                for &size in &n {
                    for a in
                        run_ablations(size, steps.unwrap_or_else(|| default_steps(size)), warmup)?
                    {
                        println!(
                            "{:<26} {:>9} {:>14} {:>12.4} {:>14} {:>12.4} {:>6.2}x",
                            a.name,
                            a.n,
                            a.baseline,
                            a.baseline_s * 1e3,
                            a.variant,
                            a.variant_s * 1e3,
                            a.ratio()
                        );
                        abl.push(a);
                    }
                }
            }
            if let Some(path) = json {
                let v = serde_json::json!({
                    "results": results.iter().map(bench_json).collect::<Vec<_>>(),
                    "ablations": abl.iter().map(|a| serde_json::json!({
                        "name": a.name, "n": a.n, "baseline": a.baseline, "baseline_s_per_step": a.baseline_s,
                        "variant": a.variant, "variant_s_per_step": a.variant_s, "ratio": a.ratio(),
                    })).collect::<Vec<_>>(),
                });
                let text = serde_json::to_string_pretty(&v)?;
                blaze_host::io::output::write_atomic(&path, text.as_bytes())?;
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Bounding radii more than 2x apart (the paper's limit) still find every
/// contact, but small particles crowd the cells sized for the large ones.
fn size_ratio_note(model: &blaze_host::engine::model::Model) -> Option<String> {
    let (lo, hi) = model
        .types
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), t| {
            (lo.min(t.radius), hi.max(t.radius))
        });
    (hi > 2.0 * lo).then(|| {
        format!(
            "note: bounding radii differ by {:.1}x (over the paper's 2x): every contact is still found, but cells \
             sized for the largest ({:.3e} m) hold many small particles, which costs time",
            hi / lo,
            2.0 * hi
        )
    })
}

fn shares(p: &PhaseTimes) -> [f64; 4] {
    let t = p.total().as_secs_f64().max(1e-12);
    [p.sort, p.contact, p.world, p.integrate].map(|d| 100.0 * d.as_secs_f64() / t)
}

fn parse_narrow_phase(s: &str) -> anyhow::Result<NarrowPhase> {
    NarrowPhase::parse(s).ok_or_else(|| {
        anyhow::anyhow!(blaze_host::Error::BadOption {
            option: "--narrow-phase".into(),
            value: s.into(),
            reason: "must be flat, dynamic, split or auto".into(),
        })
    })
}

fn bench_json(r: &BenchResult) -> serde_json::Value {
    let sh = shares(&r.phases);
    serde_json::json!({
        "device": r.device,
        "scene": r.scene,
        "narrow_phase": r.narrow_phase,
        "n": r.n,
        "coordination": r.coordination,
        "steps": r.steps,
        "wall_s": r.wall_s,
        "steps_per_s": r.steps_per_s,
        "particle_steps_per_s": r.particle_steps_per_s,
        "phase_share_percent": { "sort": sh[0], "contact": sh[1], "world": sh[2], "integrate": sh[3] },
    })
}

/// Where the view listens: loopback, or every interface with `--public`
/// (the server then insists on its token).
fn view_endpoint(port: u16, public: bool) -> (std::net::SocketAddr, blaze_host::view::ViewOptions) {
    let ip = if public { [0, 0, 0, 0] } else { [127, 0, 0, 1] };
    let opts = blaze_host::view::ViewOptions {
        allow_remote: public,
        ..Default::default()
    };
    (std::net::SocketAddr::from((ip, port)), opts)
}

/// `blaze view DIR`: serves the run's last frame until interrupted. A
/// replay has nothing to steer, so commands are answered and dropped.
fn view_replay(dir: &std::path::Path, port: u16, public: bool) -> anyhow::Result<ExitCode> {
    use blaze_host::view::{replay::serve_replay, ViewError};
    let (addr, opts) = view_endpoint(port, public);
    let server = match serve_replay(dir, addr, &opts) {
        // An input error keeps its exit code 2.
        Err(ViewError::Run(e)) => return Err(e.into()),
        other => other?,
    };
    // On stderr, as `run --view` prints them: stdout is for data.
    eprintln!("view: {}", server.url());
    eprintln!("from another machine: {}", server.ssh_line());
    loop {
        std::thread::sleep(std::time::Duration::from_millis(500));
        for c in server.drain_commands() {
            eprintln!("replay: ignoring {}", c.to_json());
        }
    }
}

/// The view server of a live run, its address printed for the user.
fn live_view(
    model: &blaze_host::engine::model::Model,
    port: u16,
    public: bool,
) -> anyhow::Result<blaze_host::view::live::LiveView> {
    use blaze_host::view::{scene::ViewScene, ViewServer};
    let (addr, opts) = view_endpoint(port, public);
    let server = ViewServer::start(addr, ViewScene::from_model(model), &opts)?;
    eprintln!("view: {}", server.url());
    eprintln!("from another machine: {}", server.ssh_line());
    Ok(blaze_host::view::live::LiveView::new(
        server,
        model.gravity,
        model.domain,
    ))
}

/// A fresh directory for `blaze view SCENE`'s outputs: never one that
/// exists.
fn view_out_dir(scene: &std::path::Path) -> anyhow::Result<PathBuf> {
    let stem = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let base = std::env::temp_dir().join(format!("blaze-view-{stem}-{}", std::process::id()));
    anyhow::ensure!(!base.exists(), "{} exists already", base.display());
    eprintln!("outputs in {}", base.display());
    Ok(base)
}

/// The memory estimates of a run on the CPU and on the GPU, in words.
fn memory_words(model: &blaze_host::engine::model::Model, precision: Precision) -> String {
    use blaze_host::engine::memory::{available_host, estimate, words};
    let cpu = estimate(model, Device::Cpu, precision);
    let gpu = estimate(model, Device::Gpu, Precision::F32);
    let have = available_host().map_or("unknown".to_string(), words);
    format!(
        "about {} on the CPU; on the GPU {} of device memory and {} of host; {have} of host memory available",
        words(cpu.host),
        words(gpu.device),
        words(gpu.host)
    )
}

/// `--out` is a new or empty directory, or `--overwrite` says to write over
/// what is there: found before the scene loads, so nothing a user made is
/// replaced unasked and bad output paths exit 2 with nothing written.
fn check_out_dir(out: &std::path::Path, overwrite: bool) -> blaze_host::Result<()> {
    let bad = |reason: &str| blaze_host::Error::BadOption {
        option: "--out".into(),
        value: out.display().to_string(),
        reason: reason.into(),
    };
    match std::fs::read_dir(out).map(|mut e| e.next().is_some()) {
        Ok(true) if !overwrite => Err(bad(
            "holds files already (an earlier run?); pass --overwrite to replace them, or name a new directory",
        )),
        Ok(_) => Ok(()),
        Err(_) if out.exists() => Err(bad("exists and is not a directory")),
        Err(_) => creatable(out).map_err(|r| bad(&r)),
    }
}

/// A directory can be made at `out` (which does not exist): its nearest
/// existing ancestor is a directory we can write in, tried with a file
/// made and removed there, so that nothing is left.
fn creatable(out: &std::path::Path) -> Result<(), String> {
    let abs = std::path::absolute(out).map_err(|e| format!("cannot be resolved: {e}"))?;
    let Some(base) = abs.ancestors().skip(1).find(|a| a.exists()) else {
        return Ok(());
    };
    if !base.is_dir() {
        return Err(format!("{} is not a directory", base.display()));
    }
    let probe = base.join(format!(".blaze-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(format!("cannot be created in {}: {e}", base.display())),
    }
}
