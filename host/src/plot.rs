//! Plots of `stats.csv` through plotters: kinetic energy against time, and
//! where the scene has a discharge, the discharged mass and the flow rate
//! against time, each as SVG and PNG, labelled in an embedded font.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::output::{write_atomic, StatsTable};

/// The labels' font, embedded (see host/assets/README.md).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

/// Registers the embedded font with plotters once; every chart (SVG or
/// PNG) measures its text with it.
pub fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    })
}

struct Series {
    title: &'static str,
    y_label: &'static str,
    file: &'static str,
    points: Vec<(f64, f64)>,
    log_y: bool,
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    s: &Series,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (t0, t1) = s
        .points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
    let mut b = ChartBuilder::on(&root);
    b.caption(s.title, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(42)
        .y_label_area_size(80);
    if s.log_y {
        let pos: Vec<f64> = s.points.iter().map(|p| p.1).filter(|v| *v > 0.0).collect();
        let lo = pos.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = pos.iter().cloned().fold(0.0, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo / 2.0, hi * 2.0)
        } else {
            (1e-12, 1.0)
        };
        let mut c = b
            .build_cartesian_2d(t0..t1, (lo..hi).log_scale())
            .map_err(e)?;
        c.configure_mesh()
            .x_desc("time (s)")
            .y_desc(s.y_label)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(e)?;
        c.draw_series(LineSeries::new(
            s.points.iter().copied().filter(|p| p.1 > 0.0),
            BLUE.stroke_width(2),
        ))
        .map_err(e)?;
    } else {
        let lo = s.points.iter().map(|p| p.1).fold(0.0, f64::min);
        let hi = s.points.iter().map(|p| p.1).fold(0.0, f64::max);
        let hi = if hi > lo { hi * 1.05 } else { lo + 1.0 };
        let mut c = b.build_cartesian_2d(t0..t1, lo..hi).map_err(e)?;
        c.configure_mesh()
            .x_desc("time (s)")
            .y_desc(s.y_label)
            .draw()
            .map_err(e)?;
        c.draw_series(LineSeries::new(
            s.points.iter().copied(),
            BLUE.stroke_width(2),
        ))
        .map_err(e)?;
    }
    root.present().map_err(e)
}

/// Writes the plots of `stats` into `dir`; returns the files written.
pub fn plot_stats(stats: &Path, dir: &Path) -> Result<Vec<PathBuf>> {
    let t = StatsTable::read(stats)?;
    let time = t.column("time_s").unwrap_or_default();
    let mut series = Vec::new();
    if let (Some(a), Some(b)) = (t.column("ke_trans_J"), t.column("ke_rot_J")) {
        series.push(Series {
            title: "kinetic energy",
            y_label: "kinetic energy (J)",
            file: "energy",
            points: time
                .iter()
                .zip(a.iter().zip(&b))
                .map(|(t, (a, b))| (*t, a + b))
                .collect(),
            log_y: true,
        });
    }
    if let Some(m) = t.column("discharged_mass_kg") {
        series.push(Series {
            title: "discharged mass",
            y_label: "mass (kg)",
            file: "discharge",
            points: time.iter().copied().zip(m).collect(),
            log_y: false,
        });
    }
    if let Some(q) = t.column("flow_rate_kg_per_s") {
        series.push(Series {
            title: "flow rate (sliding window)",
            y_label: "flow rate (kg/s)",
            file: "flow_rate",
            points: time.iter().copied().zip(q).collect(),
            log_y: false,
        });
    }
    if series.is_empty() {
        return Err(Error::SceneSyntax {
            file: stats.display().to_string(),
            message: "no column to plot (ke_trans_J and ke_rot_J, or discharged_mass_kg)".into(),
        });
    }
    std::fs::create_dir_all(dir).map_err(|source| Error::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let fail = |f: &str, e: String| Error::Backend(format!("cannot draw {f}: {e}"));
    let png_ok = font_ready();
    if !png_ok {
        return Err(Error::Backend("the embedded plot font did not load".into()));
    }
    let mut written = Vec::new();
    for s in &series {
        let mut svg = String::new();
        draw(
            SVGBackend::with_string(&mut svg, (800, 500)).into_drawing_area(),
            s,
        )
        .map_err(|e| fail(s.file, e))?;
        let p = dir.join(format!("{}.svg", s.file));
        write_atomic(&p, svg.as_bytes())?;
        written.push(p);
        {
            let (w, h) = (800u32, 500u32);
            let mut buf = vec![0u8; (w * h * 3) as usize];
            draw(
                BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
                s,
            )
            .map_err(|e| fail(s.file, e))?;
            let p = dir.join(format!("{}.png", s.file));
            crate::render::write_png(
                &crate::render::Image {
                    width: w,
                    height: h,
                    rgb: buf,
                },
                &p,
            )?;
            written.push(p);
        }
    }
    Ok(written)
}
