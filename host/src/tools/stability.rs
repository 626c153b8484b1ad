//! The stability map: the largest stable time step of the linear
//! spring-dashpot under blaze's integrator, for damping ratios 0 to 0.9,
//! against the central-difference bound `2/w0 (sqrt(1 + zeta^2) - zeta)`.
//!
//! Each point bisects the step of a bead resting on a plane under gravity
//! (one contact, effective mass m), started a hair above it. A step counts
//! as unstable when the bead's kinetic energy passes 10^6 times the energy
//! it started with (potential energy above the rest position) within 4,000
//! steps: an unstable step grows it geometrically, a stable one keeps it
//! bounded, however large its oscillation near the limit.

use std::path::Path;

use blaze_kernels::closed_form;

use crate::engine::sim::{build_backend, Device, Precision};
use crate::error::{Error, Result};
use crate::io::output::write_atomic;
use crate::scene::builder::{Contact, Particles, SceneBuilder, Wall};
use crate::scene::{parse_scene, LoadOptions};

const R: f64 = 0.01;
const DENSITY: f64 = 2500.0;
const KN: f64 = 1.0e4;
const STEPS: u64 = 4000;

fn bead_mass() -> f64 {
    DENSITY * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3)
}

/// The bead 10 um above its plane, under damping ratio `zeta`, at `dt`.
fn bead_scene(zeta: f64, dt: f64) -> String {
    SceneBuilder::new()
        .dt(dt)
        .steps(STEPS)
        .material("m")
        .contact("m", "m", Contact::linear(KN).damping_ratio(zeta))
        .sphere_type("bead", R, DENSITY, "m")
        .wall(Wall::floor("m"))
        .particles(Particles::list("bead").at([0.0, 0.0, R + 1e-5]))
        .to_toml()
}

/// Whether `dt` is stable for damping ratio `zeta`.
pub fn is_stable(zeta: f64, dt: f64) -> Result<bool> {
    let model = parse_scene(
        &bead_scene(zeta, dt),
        "<stability>",
        &LoadOptions {
            force_dt: true,
            trace: vec![],
        },
    )?;
    let mut b = build_backend(&model, Device::Cpu, Precision::F64)?;
    let m = bead_mass();
    let g = 9.81;
    // Energy above the rest position: the 1e-5 m drop plus the spring's
    // rest compression m g / k.
    let e0 = m * g * (1e-5 + m * g / KN);
    for _ in 0..STEPS {
        match b.step() {
            Ok(()) => {}
            Err(_) => return Ok(false),
        }
        let r = b.snapshot()?[0];
        let v2: f64 = r.vel.iter().map(|v| v * v).sum();
        if !(0.5 * m * v2 <= 1.0e6 * e0) {
            return Ok(false);
        }
    }
    Ok(true)
}

/// One point of the map.
#[derive(Clone, Copy, Debug)]
pub struct StabilityPoint {
    pub zeta: f64,
    /// Largest stable step found, over `2 sqrt(m/k)`.
    pub measured: f64,
    /// The central-difference bound, over `2 sqrt(m/k)`.
    pub theory: f64,
}

/// Bisects the largest stable step for each damping ratio.
pub fn stability_map(zetas: &[f64]) -> Result<Vec<StabilityPoint>> {
    let m = bead_mass();
    let crit0 = closed_form::critical_time_step(KN, m, 0.0);
    let mut out = Vec::new();
    for &zeta in zetas {
        let (mut lo, mut hi) = (0.05, 3.0);
        if !is_stable(zeta, lo * crit0)? {
            return Err(Error::Simulation {
                step: 0,
                reason: format!("zeta {zeta}: unstable even at 0.05 of the bound"),
            });
        }
        for _ in 0..24 {
            let mid = 0.5 * (lo + hi);
            if is_stable(zeta, mid * crit0)? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        out.push(StabilityPoint {
            zeta,
            measured: lo,
            theory: closed_form::critical_time_step(KN, m, zeta) / crit0,
        });
    }
    Ok(out)
}

/// Writes `stability.csv` and `stability.svg` into `dir`.
pub fn write_map(points: &[StabilityPoint], dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut csv =
        String::from("damping_ratio,measured_dt_over_2sqrt_m_k,theory_dt_over_2sqrt_m_k\n");
    for p in points {
        csv.push_str(&format!("{},{:.6},{:.6}\n", p.zeta, p.measured, p.theory));
    }
    write_atomic(&dir.join("stability.csv"), csv.as_bytes())?;
    let svg =
        chart(points).map_err(|e| Error::Backend(format!("cannot draw the stability map: {e}")))?;
    write_atomic(&dir.join("stability.svg"), svg.as_bytes())
}

fn chart(points: &[StabilityPoint]) -> std::result::Result<String, Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    crate::io::plot::font_ready();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let top = points
            .iter()
            .map(|p| p.measured.max(p.theory))
            .fold(1.0, f64::max)
            * 1.1;
        let mut c = ChartBuilder::on(&root)
            .caption(
                "largest stable step of the spring-dashpot (dt / 2 sqrt(m/k))",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..0.95, 0.0..top)?;
        c.configure_mesh()
            .x_desc("damping ratio zeta")
            .y_desc("dt / 2 sqrt(m/k)")
            .light_line_style(WHITE)
            .draw()?;
        c.draw_series(LineSeries::new(
            points.iter().map(|p| (p.zeta, p.theory)),
            BLACK.stroke_width(2),
        ))?
        .label("central-difference bound")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        c.draw_series(
            points
                .iter()
                .map(|p| Circle::new((p.zeta, p.measured), 5, BLUE.filled())),
        )?
        .label("measured (blaze)")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLUE.filled()));
        c.draw_series(LineSeries::new(
            points.iter().map(|p| (p.zeta, 0.1)),
            RED.stroke_width(1),
        ))?
        .label("default dt_safety = 0.1")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}
