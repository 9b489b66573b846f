//! A sweep's plots of every metric against every numeric varied parameter
//! (`<metric>_vs_<param>.svg`): the runs as dots, the mean over the runs at each value as
//! a line, min-max whiskers; and the axes shared with the Pareto plots.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};

use crate::sweep::plan::Plan;
use crate::sweep::records::{RunRecord, metric};

/// A plotting error as an [`anyhow::Error`].
pub(crate) fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("{e}")
}

/// An axis range covering the values, padded; a fraction's axis is [0, 1.05] when the
/// values fit.
pub(crate) fn axis(values: impl Iterator<Item = f64>, fraction: bool) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    if fraction && lo >= 0.0 && hi <= 1.0 {
        return 0.0..1.05;
    }
    let pad = if hi > lo { 0.08 * (hi - lo) } else { 0.5_f64.max(0.1 * hi.abs()) };
    (lo - pad)..(hi + pad)
}

/// Runs grouped by the value of one numeric parameter: (value, metric of each run).
type Groups = Vec<(f64, Vec<f64>)>;

fn draw_metric_vs_param(param: &str, metric_path: &str, unit: &str, groups: &Groups, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (700, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let all = || groups.iter().flat_map(|g| g.1.iter().copied());
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{metric_path} vs {param}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(axis(groups.iter().map(|g| g.0), false), axis(all(), unit == "fraction"))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc(param).y_desc(format!("{metric_path} ({unit})")).draw().map_err(plot_err)?;
    chart
        .draw_series(groups.iter().flat_map(|(x, ys)| ys.iter().map(|&y| Circle::new((*x, y), 3, RGBColor(150, 150, 150).filled()))))
        .map_err(plot_err)?;
    let stats: Vec<(f64, f64, f64, f64)> = groups
        .iter()
        .filter(|g| !g.1.is_empty())
        .map(|(x, ys)| {
            let mean = ys.iter().sum::<f64>() / ys.len() as f64;
            let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
            (*x, mean, lo, hi)
        })
        .collect();
    chart
        .draw_series(stats.iter().map(|&(x, _, lo, hi)| PathElement::new(vec![(x, lo), (x, hi)], BLUE.stroke_width(1))))
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new(stats.iter().map(|s| (s.0, s.1)), BLUE.stroke_width(2)))
        .map_err(plot_err)?
        .label("mean (whiskers: min-max)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart.draw_series(stats.iter().map(|s| Circle::new((s.0, s.1), 4, BLUE.filled()))).map_err(plot_err)?;
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

/// A file-name-safe form of a dotted key.
fn slug(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect()
}

/// Draws every metric of `metrics` (path, unit) against every numeric varied
/// parameter into `out`; returns each plot's title and file.
///
/// # Errors
/// A plot that cannot be written, named.
pub(crate) fn metric_plots(out: &Path, plan: &Plan, records: &[RunRecord], metrics: &[(&str, &str)]) -> Result<Vec<(String, PathBuf)>> {
    let numeric: Vec<&String> = plan
        .varied
        .iter()
        .filter(|p| plan.runs.iter().all(|r| r.params.get(p.as_str()).is_some_and(serde_json::Value::is_number)))
        .collect();
    let mut plots: Vec<(String, PathBuf)> = Vec::new();
    for p in &numeric {
        for (m, unit) in metrics {
            let mut xs: Vec<(f64, Option<f64>)> = records
                .iter()
                .filter_map(|r| Some((r.params.get(p.as_str()).and_then(serde_json::Value::as_f64)?, metric(r, m))))
                .collect();
            xs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut groups: Groups = Vec::new();
            for (x, y) in xs {
                match groups.last_mut() {
                    Some(g) if g.0 == x => g.1.extend(y),
                    _ => groups.push((x, y.into_iter().collect())),
                }
            }
            if groups.iter().all(|g| g.1.is_empty()) {
                continue;
            }
            let file = format!("{}_vs_{}.svg", slug(m), slug(p));
            let path = out.join(&file);
            draw_metric_vs_param(p, m, unit, &groups, &path).with_context(|| format!("cannot write {}", path.display()))?;
            plots.push((format!("{m} vs {p}"), path));
        }
    }
    Ok(plots)
}
