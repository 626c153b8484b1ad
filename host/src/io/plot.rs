//! Plots of `stats.csv` through plotters: kinetic energy against time, and
//! where the scene has a discharge, the discharged mass and the flow rate
//! against time, each as SVG and PNG, labelled in an embedded font.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::io::output::{write_atomic, StatsTable};

/// The labels' font, embedded (see host/assets/README.md).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSansMono.ttf");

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

/// A gap in time this many times the usual spacing of the rows breaks the
/// line: rows lost between the pieces of a long run are then drawn as
/// missing, not as a straight line across them.
const GAP_FACTOR: f64 = 4.0;

/// `points` (in time order) cut into runs wherever the time step exceeds
/// [`GAP_FACTOR`] times the median step.
fn runs(points: &[(f64, f64)]) -> Vec<&[(f64, f64)]> {
    let mut steps: Vec<f64> = points
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .filter(|d| *d > 0.0)
        .collect();
    steps.sort_by(f64::total_cmp);
    let Some(&median) = steps.get(steps.len() / 2) else {
        return vec![points];
    };
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..points.len() {
        if points[k].0 - points[k - 1].0 > GAP_FACTOR * median {
            out.push(&points[start..k]);
            start = k;
        }
    }
    out.push(&points[start..]);
    out
}

/// The line through `points`, broken at gaps ([`runs`]); a run of one row
/// is a dot.
fn draw_runs<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    c: &mut ChartContext<'_, DB, CT>,
    points: &[(f64, f64)],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for run in runs(points) {
        c.draw_series(LineSeries::new(run.iter().copied(), BLUE.stroke_width(2)))?;
        if let [p] = run {
            c.draw_series(std::iter::once(Circle::new(*p, 2, BLUE.filled())))?;
        }
    }
    Ok(())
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
        let positive: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.1 > 0.0).collect();
        draw_runs(&mut c, &positive).map_err(e)?;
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
        draw_runs(&mut c, &s.points).map_err(e)?;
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
            crate::io::render::write_png(
                &crate::io::render::Image {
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

#[cfg(test)]
mod tests {
    use super::runs;

    #[test]
    fn a_gap_in_the_rows_breaks_the_line() {
        // Rows every 0.5 s, a shorter one where a piece was cut, then 4 s lost.
        let p = [
            (0.0, 1.0),
            (0.5, 1.0),
            (0.7, 1.0),
            (1.0, 1.0),
            (5.0, 1.0),
            (5.5, 1.0),
        ];
        let r = runs(&p);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0], &p[..4]);
        assert_eq!(r[1], &p[4..]);
        // Even rows: one run; a single row: itself.
        let even: Vec<(f64, f64)> = (0..10).map(|k| (k as f64, 0.0)).collect();
        assert_eq!(runs(&even).len(), 1);
        assert_eq!(runs(&p[..1]), vec![&p[..1]]);
    }
}
