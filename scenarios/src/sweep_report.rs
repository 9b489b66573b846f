//! The outputs of a sweep, all written from its plan and `runs.jsonl` (so a resumed or
//! merged sweep gives the same files as an uninterrupted one):
//! - `summary.csv`: one row per recorded run in run order (run, key, seed, each varied
//!   parameter, each metric present in some report, error);
//! - `<metric>_vs_<param>.svg`: every metric against every numeric varied parameter,
//!   the runs as dots, the mean over the runs at each value as a line, min-max whiskers;
//! - `pareto_recall_precision.svg` (when the reports have perception figures) and
//!   `pareto_success_damage.svg`: every run as a dot and the Pareto front highlighted,
//!   with the best setting named (highest recall x precision on the front; highest
//!   success rate on the front with collateral damage <= [`COLLATERAL_LIMIT`]);
//! - `report.html`: one self-contained page (the SVGs inlined) with the sweep, the
//!   gate results, the Pareto fronts, the plots and a table of the runs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};

use crate::gate::lookup;
use crate::sweep::{Plan, RunRecord, write_atomic};

/// The figures collected from each report (dotted path in the report, unit or kind).
pub const METRICS: [(&str, &str); 11] = [
    ("harvest.success_rate", "fraction"),
    ("harvest.collateral_damage_rate", "fraction"),
    ("harvest.harvested_damage_rate", "fraction"),
    ("harvest.throughput_spears_per_s", "spears/s"),
    ("harvest.cut_height_error_mm_rmse", "mm"),
    ("perception.recall", "fraction"),
    ("perception.precision", "fraction"),
    ("perception.localisation_rmse_mm", "mm"),
    ("perception.height_rmse_mm", "mm"),
    ("perception.latency_ms_median", "ms"),
    ("timing.real_time_factor", "sim s / wall s"),
];

/// Largest collateral damage rate of the "best harvest" setting, fraction.
pub const COLLATERAL_LIMIT: f64 = 0.05;

/// A metric of a record, when its report has it as a number.
#[must_use]
pub fn metric(r: &RunRecord, path: &str) -> Option<f64> {
    r.report.as_ref().and_then(|v| lookup(v, path)).and_then(serde_json::Value::as_f64)
}

/// Indices of the non-dominated points when maximising both coordinates: no other point
/// is at least as good in both and better in one. Ties (equal points) all stay.
#[must_use]
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (a, b) = points[i];
            !points.iter().any(|&(x, y)| x >= a && y >= b && (x > a || y > b))
        })
        .collect()
}

/// The first index with the largest score (ties go to the lowest run).
fn first_max(indices: impl Iterator<Item = usize>, score: impl Fn(usize) -> f64) -> Option<usize> {
    indices.fold(None, |best: Option<usize>, i| match best {
        Some(b) if score(b) >= score(i) => Some(b),
        _ => Some(i),
    })
}

/// A run on a Pareto plot.
#[derive(Debug, Clone)]
struct Dot {
    run: usize,
    key: String,
    x: f64,
    y: f64,
}

/// What a Pareto plot shows: its file, title and axis labels.
struct ParetoSpec {
    file: &'static str,
    title: &'static str,
    x_label: &'static str,
    y_label: &'static str,
}

/// Result of one Pareto analysis.
struct Pareto {
    spec: ParetoSpec,
    dots: Vec<Dot>,
    front: Vec<usize>,
    best: Option<usize>,
    best_text: String,
}

fn pareto_recall_precision(records: &[RunRecord]) -> Option<Pareto> {
    let dots: Vec<Dot> = records
        .iter()
        .filter_map(|r| {
            Some(Dot { run: r.run, key: r.key.clone(), x: metric(r, "perception.recall")?, y: metric(r, "perception.precision")? })
        })
        .collect();
    if dots.is_empty() {
        return None;
    }
    let front = pareto_front(&dots.iter().map(|d| (d.x, d.y)).collect::<Vec<_>>());
    let best = first_max(front.iter().copied(), |i| dots[i].x * dots[i].y);
    let best_text = best.map_or_else(String::new, |i| {
        let d = &dots[i];
        format!("run {} ({}): recall {:.3}, precision {:.3} (recall x precision {:.3})", d.run, d.key, d.x, d.y, d.x * d.y)
    });
    Some(Pareto {
        spec: ParetoSpec {
            file: "pareto_recall_precision.svg",
            title: "perception: recall vs precision",
            x_label: "recall",
            y_label: "precision",
        },
        dots,
        front,
        best,
        best_text,
    })
}

fn pareto_success_damage(records: &[RunRecord]) -> Option<Pareto> {
    // Plotted as (collateral, success); the front maximises (success, -collateral).
    let dots: Vec<Dot> = records
        .iter()
        .filter_map(|r| {
            Some(Dot {
                run: r.run,
                key: r.key.clone(),
                x: metric(r, "harvest.collateral_damage_rate")?,
                y: metric(r, "harvest.success_rate")?,
            })
        })
        .collect();
    if dots.is_empty() {
        return None;
    }
    let front = pareto_front(&dots.iter().map(|d| (-d.x, d.y)).collect::<Vec<_>>());
    let best = first_max(front.iter().copied().filter(|&i| dots[i].x <= COLLATERAL_LIMIT), |i| dots[i].y);
    let best_text = best.map_or_else(
        || format!("no run on the front has collateral damage <= {:.0} %", 100.0 * COLLATERAL_LIMIT),
        |i| {
            let d = &dots[i];
            format!("run {} ({}): success {:.1} %, collateral damage {:.1} %", d.run, d.key, 100.0 * d.y, 100.0 * d.x)
        },
    );
    Some(Pareto {
        spec: ParetoSpec {
            file: "pareto_success_damage.svg",
            title: "harvest: success vs collateral damage",
            x_label: "collateral damage rate",
            y_label: "success rate",
        },
        dots,
        front,
        best,
        best_text,
    })
}

fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("{e}")
}

/// An axis range covering the values, padded; a fraction's axis is [0, 1.05] when the
/// values fit.
fn axis(values: impl Iterator<Item = f64>, fraction: bool) -> std::ops::Range<f64> {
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

fn draw_pareto(p: &Pareto, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (700, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let fraction_x = p.spec.file != "pareto_success_damage.svg";
    let mut chart = ChartBuilder::on(&root)
        .caption(p.spec.title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(axis(p.dots.iter().map(|d| d.x).chain([0.0]), fraction_x), axis(p.dots.iter().map(|d| d.y), true))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc(p.spec.x_label).y_desc(p.spec.y_label).draw().map_err(plot_err)?;
    chart.draw_series(p.dots.iter().map(|d| Circle::new((d.x, d.y), 3, RGBColor(150, 150, 150).filled()))).map_err(plot_err)?;
    let mut front: Vec<(f64, f64)> = p.front.iter().map(|&i| (p.dots[i].x, p.dots[i].y)).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    chart
        .draw_series(LineSeries::new(front.clone(), RED.stroke_width(2)))
        .map_err(plot_err)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart.draw_series(front.iter().map(|&q| Circle::new(q, 5, RED.filled()))).map_err(plot_err)?;
    if let Some(b) = p.best {
        let d = &p.dots[b];
        chart
            .draw_series([Circle::new((d.x, d.y), 9, GREEN.stroke_width(3))])
            .map_err(plot_err)?
            .label(format!("best: run {}", d.run))
            .legend(|(x, y)| Circle::new((x + 10, y), 5, GREEN.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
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

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() }
}

fn param_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

fn html(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// An SVG file's text for inlining (without its XML declaration).
fn inline_svg(path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(match text.find("<svg") {
        Some(i) => text[i..].to_owned(),
        None => text,
    })
}

/// Writes `summary.csv`, the plots and `report.html` into `out`; returns the report's path.
///
/// # Errors
/// A file that cannot be written, named.
pub fn write(out: &Path, plan: &Plan, records: &[RunRecord]) -> Result<PathBuf> {
    let metrics: Vec<(&str, &str)> = METRICS.iter().copied().filter(|(m, _)| records.iter().any(|r| metric(r, m).is_some())).collect();
    // summary.csv
    let mut csv = String::from("run,key,seed");
    for p in &plan.varied {
        let _ = write!(csv, ",{}", csv_field(p));
    }
    for (m, _) in &metrics {
        let _ = write!(csv, ",{m}");
    }
    csv.push_str(",gates_failed,error\n");
    for r in records {
        let _ = write!(csv, "{},{},{}", r.run, csv_field(&r.key), r.seed);
        for p in &plan.varied {
            let _ = write!(csv, ",{}", csv_field(&r.params.get(p).map(param_text).unwrap_or_default()));
        }
        for (m, _) in &metrics {
            let _ = write!(csv, ",{}", metric(r, m).map(|v| v.to_string()).unwrap_or_default());
        }
        let _ = writeln!(csv, ",{},{}", r.gates_failed.len(), csv_field(r.error.as_deref().unwrap_or("")));
    }
    let csv_path = out.join("summary.csv");
    write_atomic(&csv_path, csv.as_bytes())?;

    // Metric against each numeric varied parameter.
    let numeric: Vec<&String> = plan
        .varied
        .iter()
        .filter(|p| plan.runs.iter().all(|r| r.params.get(p.as_str()).is_some_and(serde_json::Value::is_number)))
        .collect();
    let mut plots: Vec<(String, PathBuf)> = Vec::new();
    for p in &numeric {
        for (m, unit) in &metrics {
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
    let paretos: Vec<Pareto> = [pareto_recall_precision(records), pareto_success_damage(records)].into_iter().flatten().collect();
    for p in &paretos {
        let path = out.join(p.spec.file);
        draw_pareto(p, &path).with_context(|| format!("cannot write {}", path.display()))?;
    }

    // report.html
    let failed_runs = records.iter().filter(|r| r.error.is_some()).count();
    let gated = records.iter().filter(|r| !r.gates_failed.is_empty()).count();
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>sweep {name}</title><style>\
         body{{font-family:sans-serif;margin:2em;max-width:1400px}} table{{border-collapse:collapse;font-size:13px}} \
         td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}} th{{background:#eee}} .fail{{color:#b00}} .ok{{color:#070}} \
         figure{{display:inline-block;margin:0.5em}}</style></head><body>\n<h1>Sweep <code>{name}</code></h1>\n<p>{desc}</p>\n\
         <p>sweep file <code>{sweep}</code>, base scenario <code>{base}</code>, perception <code>{perc}</code>, seeds {seeds:?}; \
         varied: {varied}.</p>\n<p>{rec} of {planned} runs recorded, {failed_runs} failed, {gated} failed a gate.</p>\n",
        name = html(&plan.name),
        desc = html(&plan.description),
        sweep = html(&plan.sweep),
        base = html(&plan.base),
        perc = html(&plan.perception),
        seeds = plan.seeds,
        varied = if plan.varied.is_empty() {
            "nothing".into()
        } else {
            plan.varied.iter().map(|v| format!("<code>{}</code>", html(v))).collect::<Vec<_>>().join(", ")
        },
        rec = records.len(),
        planned = plan.runs.len(),
    );
    if !plan.set.is_empty() {
        let set: Vec<String> = plan.set.iter().map(|(k, v)| format!("<code>{} = {}</code>", html(k), html(&v.to_string()))).collect();
        let _ = writeln!(h, "<p>fixed: {}</p>", set.join(", "));
    }
    h.push_str("<h2>Gates</h2>\n");
    let gate = serde_json::to_value(plan.gate).unwrap_or_default();
    let bounds: Vec<String> = gate
        .as_object()
        .map(|o| o.iter().filter(|(_, v)| !v.is_null()).map(|(k, v)| format!("<code>{k} = {v}</code>")).collect())
        .unwrap_or_default();
    let _ = writeln!(
        h,
        "<p>sweep gate: {} (each run's scenario <code>[gate]</code> is checked too; a failed run fails).</p>",
        if bounds.is_empty() { "none".into() } else { bounds.join(", ") }
    );
    if gated == 0 {
        let _ = writeln!(h, "<p class=\"ok\">all {} recorded runs passed.</p>", records.len());
    } else {
        h.push_str("<table><tr><th>run</th><th>key</th><th>failed gate</th></tr>\n");
        for r in records {
            for m in &r.gates_failed {
                let _ = writeln!(
                    h,
                    "<tr class=\"fail\"><td>{}</td><td>{}</td><td style=\"text-align:left\">{}</td></tr>",
                    r.run,
                    html(&r.key),
                    html(m)
                );
            }
        }
        h.push_str("</table>\n");
    }
    h.push_str("<h2>Pareto fronts</h2>\n");
    if !paretos.iter().any(|p| p.spec.file == "pareto_recall_precision.svg") {
        h.push_str("<p>recall vs precision: the reports have no perception figures (e.g. oracle targets).</p>\n");
    }
    for p in &paretos {
        let front: Vec<String> = p.front.iter().map(|&i| p.dots[i].run.to_string()).collect();
        let _ = writeln!(
            h,
            "<h3>{}</h3>\n<p>best: {}.<br>front (runs): {}.</p>\n<figure>{}</figure>",
            html(p.spec.title),
            html(&p.best_text),
            front.join(", "),
            inline_svg(&out.join(p.spec.file))?
        );
    }
    h.push_str("<h2>Metrics against the varied parameters</h2>\n");
    if plots.is_empty() {
        h.push_str("<p>no numeric varied parameter.</p>\n");
    }
    for (title, path) in &plots {
        let _ = writeln!(h, "<figure title=\"{}\">{}</figure>", html(title), inline_svg(path)?);
    }
    h.push_str("<h2>Runs</h2>\n<p>Also in <a href=\"summary.csv\">summary.csv</a>.</p>\n<table><tr><th>run</th><th>seed</th>");
    for p in &plan.varied {
        let _ = write!(h, "<th>{}</th>", html(p));
    }
    for (m, _) in &metrics {
        let _ = write!(h, "<th>{}</th>", html(m));
    }
    h.push_str("<th>gates</th><th>error</th></tr>\n");
    for r in records {
        let _ = write!(h, "<tr><td>{}</td><td>{}</td>", r.run, r.seed);
        for p in &plan.varied {
            let _ = write!(h, "<td>{}</td>", html(&r.params.get(p).map(param_text).unwrap_or_default()));
        }
        for (m, _) in &metrics {
            let _ = write!(h, "<td>{}</td>", metric(r, m).map(|v| format!("{v:.4}")).unwrap_or_default());
        }
        let gates = if r.gates_failed.is_empty() {
            "<span class=\"ok\">pass</span>".to_owned()
        } else {
            format!("<span class=\"fail\">{} failed</span>", r.gates_failed.len())
        };
        let _ = writeln!(h, "<td>{gates}</td><td style=\"text-align:left\">{}</td></tr>", html(r.error.as_deref().unwrap_or("")));
    }
    h.push_str("</table>\n</body></html>\n");
    let path = out.join("report.html");
    write_atomic(&path, h.as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn pareto_front_keeps_exactly_the_non_dominated_points() {
        // (1,1) dominates (0.5,0.5) and (1,0.5); (0.2,2) and (2,0.2) trade off; (2,0.2) twice: both stay.
        let pts = [(1.0, 1.0), (0.5, 0.5), (1.0, 0.5), (0.2, 2.0), (2.0, 0.2), (2.0, 0.2), (0.1, 1.9)];
        assert_eq!(pareto_front(&pts), vec![0, 3, 4, 5]);
        assert!(pareto_front(&[]).is_empty());
    }

    fn record(run: usize, success: f64, collateral: f64) -> RunRecord {
        RunRecord {
            run,
            key: format!("run{run}"),
            seed: 1,
            params: serde_json::Map::new(),
            report: Some(serde_json::json!({"harvest": {"success_rate": success, "collateral_damage_rate": collateral}})),
            error: None,
            gates_failed: Vec::new(),
            wall_s: 0.0,
        }
    }

    #[test]
    fn the_best_harvest_is_the_most_successful_front_point_within_the_collateral_limit() {
        // Run 2 has the highest success but 10 % collateral; runs 1 and 3 tie inside the limit.
        let recs = [record(0, 0.5, 0.0), record(1, 0.8, 0.04), record(2, 0.95, 0.10), record(3, 0.8, 0.04), record(4, 0.7, 0.06)];
        let p = pareto_success_damage(&recs).unwrap();
        let front: Vec<usize> = p.front.iter().map(|&i| p.dots[i].run).collect();
        assert_eq!(front, [0, 1, 2, 3]);
        assert_eq!(p.best.map(|i| p.dots[i].run), Some(1));
        assert!(p.best_text.contains("run 1") && p.best_text.contains("80.0 %"), "{}", p.best_text);
        let none = pareto_success_damage(&[record(0, 0.9, 0.2)]).unwrap();
        assert!(none.best.is_none() && none.best_text.contains("no run"), "{}", none.best_text);
        assert!(pareto_recall_precision(&recs).is_none(), "no perception figures");
    }

    #[test]
    fn csv_fields_with_commas_and_quotes_are_quoted() {
        assert_eq!(csv_field("a"), "a");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
    }
}
