//! A sweep's plots of every metric against every numeric varied parameter
//! (`<metric>_vs_<param>.svg`): the runs as dots, the mean over the runs at each value as
//! a line, min-max whiskers; and the axes shared with the Pareto plots.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};

use crate::sweep::plan::Plan;
use crate::sweep::points::{Point, pool_point};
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

/// The runs at one value of a numeric parameter: the value, each run's figure, and the
/// figure pooled over those runs with its bar (the 95 % interval of a rate, else the
/// runs' min-max).
struct Group {
    x: f64,
    runs: Vec<f64>,
    pooled: Option<(f64, [f64; 2])>,
    interval: bool,
}

/// A metric of a pooled point, with its 95 % interval when it is a rate.
fn pooled_metric(p: &Point, path: &str) -> Option<(f64, Option<[f64; 2]>)> {
    let (h, q) = (&p.harvest, &p.perception);
    Some(match path {
        "harvest.success_rate" => (h.success_rate, Some(h.success_ci95)),
        "harvest.collateral_damage_rate" => (h.collateral_damage_rate, Some(h.collateral_damage_ci95)),
        "harvest.harvested_damage_rate" => (h.harvested_damage_rate, Some(h.harvested_damage_ci95)),
        "harvest.throughput_spears_per_s" => (h.throughput_spears_per_s, None),
        "perception.recall" => (q.recall, Some(q.recall_ci95)),
        "perception.precision" => (q.precision, Some(q.precision_ci95)),
        "perception.localisation_rmse_mm" => (q.localisation_rmse_mm?, None),
        "perception.height_rmse_mm" => (q.height_rmse_mm?, None),
        _ => return None,
    })
}

fn draw_metric_vs_param(param: &str, metric_path: &str, unit: &str, groups: &[Group], path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (700, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let all = || groups.iter().flat_map(|g| g.runs.iter().copied().chain(g.pooled.iter().flat_map(|p| [p.0, p.1[0], p.1[1]])));
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{metric_path} vs {param}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(axis(groups.iter().map(|g| g.x), false), axis(all(), unit == "fraction"))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc(param).y_desc(format!("{metric_path} ({unit})")).draw().map_err(plot_err)?;
    chart
        .draw_series(groups.iter().flat_map(|g| g.runs.iter().map(|&y| Circle::new((g.x, y), 3, RGBColor(150, 150, 150).filled()))))
        .map_err(plot_err)?;
    let stats: Vec<(f64, f64, [f64; 2])> = groups.iter().filter_map(|g| g.pooled.map(|(v, bar)| (g.x, v, bar))).collect();
    chart
        .draw_series(stats.iter().flat_map(|&(x, _, [lo, hi])| {
            let w = 0.01 * (groups.last().map_or(1.0, |g| g.x) - groups.first().map_or(0.0, |g| g.x)).abs().max(1e-9);
            [
                PathElement::new(vec![(x, lo), (x, hi)], BLUE.stroke_width(1)),
                PathElement::new(vec![(x - w, lo), (x + w, lo)], BLUE.stroke_width(1)),
                PathElement::new(vec![(x - w, hi), (x + w, hi)], BLUE.stroke_width(1)),
            ]
        }))
        .map_err(plot_err)?;
    let label = if groups.iter().any(|g| g.interval) {
        "pooled over the runs (bars: 95 % Wilson interval)"
    } else {
        "pooled over the runs (bars: min-max of the runs)"
    };
    chart
        .draw_series(LineSeries::new(stats.iter().map(|s| (s.0, s.1)), BLUE.stroke_width(2)))
        .map_err(plot_err)?
        .label(label)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart.draw_series(stats.iter().map(|s| Circle::new((s.0, s.1), 4, BLUE.filled()))).map_err(plot_err)?;
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

/// The runs grouped by the value of numeric parameter `param`, each group pooled.
fn groups_of(records: &[RunRecord], param: &str, metric_path: &str) -> Vec<Group> {
    let mut xs: Vec<(f64, &RunRecord)> =
        records.iter().filter_map(|r| Some((r.params.get(param).and_then(serde_json::Value::as_f64)?, r))).collect();
    xs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut groups: Vec<(f64, Vec<&RunRecord>)> = Vec::new();
    for (x, r) in xs {
        match groups.last_mut() {
            Some(g) if g.0 == x => g.1.push(r),
            _ => groups.push((x, vec![r])),
        }
    }
    groups
        .into_iter()
        .map(|(x, recs)| {
            let runs: Vec<f64> = recs.iter().filter_map(|r| metric(r, metric_path)).collect();
            let reports: Vec<&serde_json::Value> = recs.iter().filter_map(|r| r.report.as_ref()).collect();
            let point = pool_point(String::new(), serde_json::Map::new(), recs.len() - reports.len(), &reports);
            let minmax = runs.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |[l, h], &v| [l.min(v), h.max(v)]);
            let (pooled, interval) = match pooled_metric(&point, metric_path) {
                Some((v, Some(ci))) if !reports.is_empty() => (Some((v, ci)), true),
                Some((v, None)) if !runs.is_empty() => (Some((v, minmax)), false),
                _ if !runs.is_empty() => (Some((runs.iter().sum::<f64>() / runs.len() as f64, minmax)), false),
                _ => (None, false),
            };
            Group { x, runs, pooled, interval }
        })
        .collect()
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
            let groups = groups_of(records, p, m);
            if groups.iter().all(|g| g.runs.is_empty()) {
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
