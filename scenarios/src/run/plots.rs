//! The plots of a run (SVG): harvest success and recall along the bed, the ground
//! speed along the bed, estimated against true spear heights, and the pipeline's
//! latency per timestep.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use crate::Scenario;
use crate::closed_loop::Report;

/// Bin width of the along-the-bed plot, m.
const PLOT_BIN_M: f64 = 0.5;

fn pe<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plot: {e}")
}

/// Success rate and recall per half metre of bed (harvestable spears binned by x).
///
/// # Errors
/// The SVG cannot be drawn or written.
pub fn along_bed(report: &Report, length_m: f64, path: &Path) -> Result<()> {
    let bins = ((length_m / PLOT_BIN_M).ceil() as usize).max(1);
    let mut counts = vec![(0usize, 0usize, 0usize); bins];
    for s in report.fates.iter().filter(|s| s.harvestable) {
        let i = ((s.base_m[0] / PLOT_BIN_M).floor().max(0.0) as usize).min(bins - 1);
        counts[i].0 += 1;
        if s.fate == sim::outcome::Fate::InTray && !s.damaged {
            counts[i].1 += 1;
        }
        if s.detected {
            counts[i].2 += 1;
        }
    }
    let root = SVGBackend::new(path, (900, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("harvest success and perception recall along the bed", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..(bins as f64 * PLOT_BIN_M), 0.0..1.05)
        .map_err(pe)?;
    chart.configure_mesh().x_desc("bed x (m)").y_desc("fraction of harvestable spears").draw().map_err(pe)?;
    let series = |k: usize| -> Vec<(f64, f64)> {
        counts
            .iter()
            .enumerate()
            .filter(|(_, c)| c.0 > 0)
            .map(|(i, c)| ((i as f64 + 0.5) * PLOT_BIN_M, (if k == 1 { c.1 } else { c.2 }) as f64 / c.0 as f64))
            .collect()
    };
    // Recall wide and light underneath, success narrow on top: both stay visible where
    // they coincide.
    for (k, colour, width, radius, label) in [(2, RGBColor(240, 160, 60), 6, 7, "recall"), (1, BLUE, 2, 4, "success")] {
        let pts = series(k);
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(width)))
            .map_err(pe)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(width)));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, radius, colour.filled()))).map_err(pe)?;
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(pe)?;
    root.present().map_err(pe)?;
    Ok(())
}

/// The rig's ground speed against the bed x under the robot (rig x + the robot's
/// mount x, `robot_x_m`), with a tick per harvestable spear at its base x (green and
/// thick: harvested; red: not).
///
/// # Errors
/// The SVG cannot be drawn or written.
pub fn speed_along_bed(report: &Report, rig: &scenes::RigPath, robot_x_m: f64, length_m: f64, path: &Path) -> Result<()> {
    let (x0, x1) = (-0.5, length_m + 0.5);
    let mut pts: Vec<(f64, f64)> = rig.knots().map(|(_, x, v)| (x + robot_x_m, v)).filter(|&(x, _)| (x0..=x1).contains(&x)).collect();
    if pts.len() < 2 {
        let v = rig.last_speed_m_per_s();
        pts = vec![(x0, v), (x1, v)];
    }
    let top = pts.iter().map(|p| p.1).fold(0.5_f64, f64::max) * 1.15;
    let root = SVGBackend::new(path, (900, 340)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("ground speed along the bed", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(x0..x1, 0.0..top)
        .map_err(pe)?;
    chart.configure_mesh().x_desc("bed x under the robot (m)").y_desc("speed (m/s)").draw().map_err(pe)?;
    chart.draw_series(LineSeries::new(pts, BLUE.stroke_width(2))).map_err(pe)?;
    let tick = 0.06 * top;
    let ticks = report.fates.iter().filter(|s| s.harvestable).map(|s| {
        let ok = s.fate == sim::outcome::Fate::InTray && !s.damaged;
        let style = if ok { RGBColor(30, 140, 60).stroke_width(3) } else { RED.stroke_width(1) };
        PathElement::new(vec![(s.base_m[0], 0.0), (s.base_m[0], tick)], style)
    });
    chart.draw_series(ticks).map_err(pe)?;
    root.present().map_err(pe)?;
    Ok(())
}

/// Estimated against true height of every detected spear, with the harvest window.
///
/// # Errors
/// The SVG cannot be drawn or written.
pub fn heights(report: &Report, scenario: &Scenario, path: &Path) -> Result<()> {
    let pts: Vec<(f64, f64, bool)> =
        report.fates.iter().filter_map(|s| s.estimated_height_m.map(|e| (s.height_m, e, s.harvestable))).collect();
    let hi = pts.iter().map(|p| p.0.max(p.1)).fold(0.3_f64, f64::max) * 1.05;
    let root = SVGBackend::new(path, (520, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("estimated vs true spear height", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..hi, 0.0..hi)
        .map_err(pe)?;
    chart.configure_mesh().x_desc("true height (m)").y_desc("estimated height (m)").draw().map_err(pe)?;
    chart.draw_series(LineSeries::new(vec![(0.0, 0.0), (hi, hi)], BLACK.mix(0.5))).map_err(pe)?;
    let w = &scenario.pipeline.decision;
    for h in [w.min_height_m, w.max_height_m] {
        chart.draw_series(LineSeries::new(vec![(0.0, h), (hi, h)], RED.mix(0.4))).map_err(pe)?;
    }
    chart.draw_series(pts.iter().map(|&(t, e, ok)| Circle::new((t, e), 4, if ok { BLUE.filled() } else { RED.filled() }))).map_err(pe)?;
    root.present().map_err(pe)?;
    Ok(())
}

/// Histogram of the pipeline's wall time per timestep.
///
/// # Errors
/// The SVG cannot be drawn or written.
pub fn latency(step_ms: &[f64], path: &Path) -> Result<()> {
    let max = step_ms.iter().copied().fold(1.0_f64, f64::max) * 1.05;
    let bins = 30usize;
    let w = max / bins as f64;
    let mut counts = vec![0u32; bins];
    for &v in step_ms {
        counts[((v / w) as usize).min(bins - 1)] += 1;
    }
    let top = f64::from(counts.iter().copied().max().unwrap_or(1)) * 1.1;
    let root = SVGBackend::new(path, (520, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("pipeline latency per timestep", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..max, 0.0..top)
        .map_err(pe)?;
    chart.configure_mesh().x_desc("wall time (ms)").y_desc("timesteps").draw().map_err(pe)?;
    chart
        .draw_series(
            counts
                .iter()
                .enumerate()
                .map(|(i, &c)| Rectangle::new([(i as f64 * w, 0.0), ((i + 1) as f64 * w, f64::from(c))], BLUE.mix(0.6).filled())),
        )
        .map_err(pe)?;
    root.present().map_err(pe)?;
    Ok(())
}
