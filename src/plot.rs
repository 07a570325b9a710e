//! Success-horizon plots: success rate against execution horizon `T_exec`, one curve per policy,
//! with 95% Wilson interval bars; and learning curves ([`plot_learning_curve`]). PNG and SVG,
//! headless (the font ships with olx).
//!
//! ```no_run
//! use olx::plot::plot_success_horizon;
//! # let points = Vec::new();
//! plot_success_horizon(&points, "Push-T M".as_ref(), "results/quickstart/success_horizon".as_ref())?;
//! // writes results/quickstart/success_horizon.png and .svg
//! # Ok::<(), olx::plot::PlotError>(())
//! ```

use crate::report::HorizonPoint;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Errors while drawing or writing a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Nothing to plot.
    #[error("no success-horizon points to plot")]
    Empty,
    /// The drawing backend failed (message from plotters).
    #[error("drawing {path}: {message}")]
    Draw {
        /// File being drawn.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Writing the file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// File being written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; failing to parse it would be a packaging bug.
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            panic!("bundled DejaVuSans.ttf could not be parsed");
        }
    });
}

/// Draws the success-horizon curves of `points` (one curve per policy and `T_o`) to
/// `<stem>.png` (900×600) and `<stem>.svg`, titled `title`. Each file is written to a temporary
/// name first and renamed, so an existing plot is replaced only by a complete one.
/// Errors when `points` is empty or a file cannot be drawn or written.
pub fn plot_success_horizon(
    points: &[HorizonPoint],
    title: &str,
    stem: &Path,
) -> Result<(PathBuf, PathBuf), PlotError> {
    if points.is_empty() {
        return Err(PlotError::Empty);
    }
    write_png_svg(
        stem,
        |root| draw(root, points, title),
        |root| draw(root, points, title),
    )
}

/// Draws a learning curve, `(environment steps, success rate)` per training iteration (NaN
/// rates, iterations in which no episode ended, are left out), to `<stem>.png` and `.svg`
/// like [`plot_success_horizon`]. Errors when no point has a rate, or a file cannot be drawn
/// or written.
pub fn plot_learning_curve(
    points: &[(f64, f64)],
    title: &str,
    stem: &Path,
) -> Result<(PathBuf, PathBuf), PlotError> {
    let xy: Vec<(f64, f64)> = points.iter().copied().filter(|p| p.1.is_finite()).collect();
    if xy.is_empty() {
        return Err(PlotError::Empty);
    }
    write_png_svg(
        stem,
        |root| draw_curve(root, &xy, title),
        |root| draw_curve(root, &xy, title),
    )
}

/// Renders a 900×600 plot to `<stem>.png` with `png` and `<stem>.svg` with `svg`, each into a
/// temporary file renamed when complete.
fn write_png_svg(
    stem: &Path,
    png_draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
    svg_draw: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
) -> Result<(PathBuf, PathBuf), PlotError> {
    register_font();
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    // Keep the real extension last: plotters picks the image encoder from it.
    let tmp = |p: &Path| {
        let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
        p.with_extension(format!("tmp{}.{ext}", std::process::id()))
    };
    let draw_err = |path: &Path| {
        let path = path.to_path_buf();
        move |e: String| PlotError::Draw {
            path: path.clone(),
            message: e,
        }
    };

    let (png_tmp, svg_tmp) = (tmp(&png), tmp(&svg));
    {
        let root = BitMapBackend::new(&png_tmp, (900, 600)).into_drawing_area();
        png_draw(&root).map_err(draw_err(&png))?;
        root.present().map_err(|e| draw_err(&png)(e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg_tmp, (900, 600)).into_drawing_area();
        svg_draw(&root).map_err(draw_err(&svg))?;
        root.present().map_err(|e| draw_err(&svg)(e.to_string()))?;
    }
    for (from, to) in [(&png_tmp, &png), (&svg_tmp, &svg)] {
        std::fs::rename(from, to).map_err(|source| PlotError::Io {
            path: to.clone(),
            source,
        })?;
    }
    Ok((png, svg))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    points: &[HorizonPoint],
    title: &str,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let max_h = points.iter().map(|p| p.t_exec).max().unwrap_or(1) as f64;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0.5f64..max_h + 0.5, 0f64..1.0)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("execution horizon T_exec")
        .y_desc("success rate (95% Wilson CI)")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .y_label_formatter(&|y| format!("{:.0}%", 100.0 * y))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(e)?;

    let mut curves: BTreeMap<(String, usize), Vec<&HorizonPoint>> = BTreeMap::new();
    for p in points {
        curves.entry((p.policy.clone(), p.t_o)).or_default().push(p);
    }
    let n_curves = curves.len();
    for (i, ((policy, t_o), mut pts)) in curves.into_iter().enumerate() {
        pts.sort_by_key(|p| p.t_exec);
        let color = Palette99::pick(i).to_rgba();
        // Spread the error bars of different curves slightly so they do not hide each other.
        let dx = if n_curves > 1 {
            0.12 * (i as f64 / (n_curves - 1) as f64 - 0.5)
        } else {
            0.0
        };
        let xy: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| (p.t_exec as f64 + dx, p.rate.rate()))
            .collect();
        chart
            .draw_series(LineSeries::new(xy.clone(), color.stroke_width(3)))
            .map_err(e)?
            .label(format!("{policy} (T_o = {t_o})"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
        chart
            .draw_series(pts.iter().zip(&xy).map(|(p, &(x, y))| {
                ErrorBar::new_vertical(x, p.ci.low, y, p.ci.high, color.stroke_width(2), 8)
            }))
            .map_err(e)?;
        chart
            .draw_series(xy.iter().map(|&c| Circle::new(c, 4, color.filled())))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

fn draw_curve<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    xy: &[(f64, f64)],
    title: &str,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let max_x = xy.iter().map(|p| p.0).fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..max_x, 0f64..1.0)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("success of the episodes ended")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .y_label_formatter(&|y| format!("{:.0}%", 100.0 * y))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(e)?;
    let color = Palette99::pick(0).to_rgba();
    chart
        .draw_series(LineSeries::new(xy.to_vec(), color.stroke_width(2)))
        .map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{success_horizon, EpisodeRecord};

    fn records() -> Vec<EpisodeRecord> {
        let mut rs = Vec::new();
        for (policy, peak) in [("markovian", 1usize), ("non_markovian", 8)] {
            for t_exec in [1usize, 2, 4, 8, 12] {
                for seed in 0..10u64 {
                    let dist = t_exec.abs_diff(peak) as u64;
                    rs.push(EpisodeRecord {
                        policy: policy.into(),
                        t_o: 2,
                        t_exec,
                        checkpoint: "c".into(),
                        seed,
                        success: seed >= dist,
                        steps: 5,
                        failure: None,
                        subtasks_done: None,
                    });
                }
            }
        }
        rs
    }

    #[test]
    fn writes_png_and_svg_with_curves() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("plots/success_horizon");
        let (png, svg) = plot_success_horizon(&success_horizon(&records()), "test", &stem).unwrap();
        let png_bytes = std::fs::read(&png).unwrap();
        assert_eq!(&png_bytes[1..4], b"PNG");
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("<svg") && svg_text.contains("non_markovian (T_o = 2)"));
        assert!(svg_text.contains("execution horizon T_exec"));
        // No temporary files left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path().join("plots"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    #[test]
    fn a_learning_curve_skips_iterations_without_episodes() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("curve");
        let pts = [(100.0, f64::NAN), (200.0, 0.25), (300.0, 0.5)];
        let (png, svg) = plot_learning_curve(&pts, "ppo", &stem).unwrap();
        assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
        assert!(std::fs::read_to_string(&svg)
            .unwrap()
            .contains("environment steps"));
        assert!(matches!(
            plot_learning_curve(&[(1.0, f64::NAN)], "t", &stem),
            Err(PlotError::Empty)
        ));
    }

    #[test]
    fn empty_input_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            plot_success_horizon(&[], "t", &dir.path().join("x")),
            Err(PlotError::Empty)
        ));
    }
}
