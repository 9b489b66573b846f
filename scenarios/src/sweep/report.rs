//! The outputs of a sweep, all written from its plan and `runs.jsonl` (so a resumed or
//! merged sweep gives the same files as an uninterrupted one):
//! - `summary.csv`: one row per recorded run in run order (run, key, seed, each varied
//!   parameter, each metric present in some report, error);
//! - `<metric>_vs_<param>.svg` ([`super::plots`]): every metric against every numeric
//!   varied parameter, the runs as dots, the mean over the runs at each value as a line,
//!   min-max whiskers;
//! - `pareto_recall_precision.svg` (when the reports have perception figures) and
//!   `pareto_success_damage.svg`: every run as a dot and the Pareto front highlighted,
//!   with the best setting named (highest recall x precision on the front; highest
//!   success rate on the front with collateral damage <=
//!   [`COLLATERAL_LIMIT`](super::pareto::COLLATERAL_LIMIT)), of [`super::pareto`];
//! - `capacity.svg` (when the sweep varies the robots or the ground speed): the design
//!   study of [`super::capacity`], spears per hour against success, the designs that
//!   clear the economic bar filled and the fastest at 95 % named;
//! - `report.html`: one self-contained page (the SVGs inlined) with the sweep, the
//!   gate results, the Pareto fronts, the plots and a table of the runs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::io::write_atomic;
use crate::sweep::capacity::{self, Design};
use crate::sweep::pareto::{Pareto, draw_pareto, pareto_recall_precision, pareto_success_damage};
use crate::sweep::plan::Plan;
use crate::sweep::plots::metric_plots;
use crate::sweep::points::{Point, pool_records};
use crate::sweep::records::{RunRecord, metric};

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
    let csv_path = out.join("summary.csv");
    write_atomic(&csv_path, summary_csv(plan, records, &metrics).as_bytes())?;
    let plots = metric_plots(out, plan, records, &metrics)?;
    // points.json and points.csv: the pooled figures of every parameter point.
    let points: Vec<Point> = pool_records(plan, records).into_iter().map(|(p, _)| p).collect();
    write_atomic(&out.join("points.json"), (serde_json::to_string_pretty(&points)? + "\n").as_bytes())?;
    write_atomic(&out.join("points.csv"), crate::sweep::points::csv(&points, &plan.varied).as_bytes())?;
    let perception_figures = records.iter().any(|r| metric(r, "perception.recall").is_some());
    let paretos: Vec<Pareto> = [perception_figures.then(|| pareto_recall_precision(&points)).flatten(), pareto_success_damage(&points)]
        .into_iter()
        .flatten()
        .collect();
    for p in &paretos {
        let path = out.join(p.spec.file);
        draw_pareto(p, &path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let designs = if capacity::is_design_study(&plan.varied) { capacity::designs(&points) } else { Vec::new() };
    if !designs.is_empty() {
        let path = out.join("capacity.svg");
        capacity::draw(&designs, &path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let mut h = String::new();
    html_head(&mut h, plan, records);
    html_gates(&mut h, plan, records);
    if !designs.is_empty() {
        html_capacity(&mut h, out, &designs)?;
    }
    html_paretos(&mut h, out, &paretos)?;
    html_plots(&mut h, &plots)?;
    pooled_table(&mut h, &points);
    html_runs(&mut h, plan, records, &metrics);
    let path = out.join("report.html");
    write_atomic(&path, h.as_bytes())?;
    Ok(path)
}

/// `summary.csv`: one row per record (run, key, seed, each varied parameter, each
/// metric, the number of failed gates, the error).
fn summary_csv(plan: &Plan, records: &[RunRecord], metrics: &[(&str, &str)]) -> String {
    let mut csv = String::from("run,key,seed");
    for p in &plan.varied {
        let _ = write!(csv, ",{}", csv_field(p));
    }
    for (m, _) in metrics {
        let _ = write!(csv, ",{m}");
    }
    csv.push_str(",gates_failed,error\n");
    for r in records {
        let _ = write!(csv, "{},{},{}", r.run, csv_field(&r.key), r.seed);
        for p in &plan.varied {
            let _ = write!(csv, ",{}", csv_field(&r.params.get(p).map(param_text).unwrap_or_default()));
        }
        for (m, _) in metrics {
            let _ = write!(csv, ",{}", metric(r, m).map(|v| v.to_string()).unwrap_or_default());
        }
        let _ = writeln!(csv, ",{},{}", r.gates_failed.len(), csv_field(r.error.as_deref().unwrap_or("")));
    }
    csv
}

/// `x.x % [lo–hi]` of a rate and its interval.
fn rate_ci(v: f64, ci: [f64; 2]) -> String {
    format!("{:.1} % [{:.0}–{:.0}]", 100.0 * v, 100.0 * ci[0], 100.0 * ci[1])
}

/// The pooled points as a table: seeds, spears, the rates with their intervals, the
/// RMSEs and the two largest loss causes.
fn pooled_table(h: &mut String, points: &[Point]) {
    h.push_str(
        "<h2>Pooled points</h2>\n<p>Each parameter point over all of its seeds: counts summed, rates from the pooled counts with \
         their 95 % Wilson intervals, RMSEs over all matched pairs. Also in <a href=\"points.csv\">points.csv</a> and \
         <a href=\"points.json\">points.json</a>.</p>\n<table><tr><th>point</th><th>seeds (failed)</th><th>harvestable</th>\
         <th>success</th><th>collateral</th><th>recall</th><th>precision</th><th>localisation RMSE (mm)</th>\
         <th>height RMSE (mm)</th><th>largest losses</th><th>gates</th></tr>\n",
    );
    let mm = |v: Option<f64>| v.map_or_else(|| "–".into(), |v| format!("{v:.2}"));
    for p in points {
        let losses: Vec<String> = p.harvest.losses.largest(2).iter().map(|(l, n)| format!("{} {n}", l.key())).collect();
        let gates = if p.gates_failed.is_empty() {
            "<span class=\"ok\">pass</span>".to_owned()
        } else {
            format!("<span class=\"fail\" title=\"{}\">{} failed</span>", html(&p.gates_failed.join("; ")), p.gates_failed.len())
        };
        let _ = writeln!(
            h,
            "<tr><td style=\"text-align:left\">{}</td><td>{} ({})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td style=\"text-align:left\">{}</td><td>{gates}</td></tr>",
            html(&p.key),
            p.seeds,
            p.runs_failed,
            p.harvest.harvestable,
            rate_ci(p.harvest.success_rate, p.harvest.success_ci95),
            rate_ci(p.harvest.collateral_damage_rate, p.harvest.collateral_damage_ci95),
            rate_ci(p.perception.recall, p.perception.recall_ci95),
            rate_ci(p.perception.precision, p.perception.precision_ci95),
            mm(p.perception.localisation_rmse_mm),
            mm(p.perception.height_rmse_mm),
            html(&losses.join(", ")),
        );
    }
    h.push_str("</table>\n");
}

/// The page's head: the sweep, its files, seeds, varied and fixed parameters, counts.
fn html_head(h: &mut String, plan: &Plan, records: &[RunRecord]) {
    let failed_runs = records.iter().filter(|r| r.error.is_some()).count();
    let gated = records.iter().filter(|r| !r.gates_failed.is_empty()).count();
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
}

/// The sweep's gate and every failed gate of the runs.
fn html_gates(h: &mut String, plan: &Plan, records: &[RunRecord]) {
    let gated = records.iter().filter(|r| !r.gates_failed.is_empty()).count();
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
}

/// The Pareto fronts with their best settings, the SVGs inlined.
fn html_paretos(h: &mut String, out: &Path, paretos: &[Pareto]) -> Result<()> {
    h.push_str("<h2>Pareto fronts</h2>\n");
    if !paretos.iter().any(|p| p.spec.file == "pareto_recall_precision.svg") {
        h.push_str("<p>recall vs precision: the reports have no perception figures (e.g. oracle targets).</p>\n");
    }
    for p in paretos {
        let front: Vec<String> = p.front.iter().map(|&i| html(&p.dots[i].key)).collect();
        let _ = writeln!(
            h,
            "<h3>{}</h3>\n<p>best: {}.<br>front (points): {}.</p>\n<figure>{}</figure>",
            html(p.spec.title),
            html(&p.best_text),
            front.join("; "),
            inline_svg(&out.join(p.spec.file))?
        );
    }
    Ok(())
}

/// The design study: the answer, the plot and every design by spears per hour.
fn html_capacity(h: &mut String, out: &Path, designs: &[Design]) -> Result<()> {
    let _ = writeln!(
        h,
        "<h2>Design study</h2>\n<p><b>{}</b>.</p>\n<p>The economic bar: success &gt; {:.0} %, collateral and harvested damage each \
         &le; {:.0} %. Spears per hour: harvested spears per hour of the rig's time over the beds.</p>\n<figure>{}</figure>",
        html(&capacity::verdict(designs)),
        100.0 * sim::outcome::BAR_SUCCESS,
        100.0 * sim::outcome::BAR_COLLATERAL,
        inline_svg(&out.join("capacity.svg"))?
    );
    h.push_str(
        "<table><tr><th>design</th><th>harvestable</th><th>success</th><th>spears/h</th><th>mean speed (m/s)</th>\
         <th>collateral</th><th>harvested damage</th><th>economic bar</th></tr>\n",
    );
    let mut order: Vec<&Design> = designs.iter().collect();
    order.sort_by(|a, b| b.spears_per_hour.total_cmp(&a.spears_per_hour));
    for d in order {
        let bar = if d.bar { "<span class=\"ok\">cleared</span>" } else { "<span class=\"fail\">not cleared</span>" };
        let _ = writeln!(
            h,
            "<tr><td style=\"text-align:left\" title=\"{}\">{}</td><td>{}</td><td>{}</td><td>{:.0}</td><td>{:.2}</td><td>{:.1} %</td><td>{:.1} %</td><td>{bar}</td></tr>",
            html(&d.key),
            html(&d.label),
            d.harvestable,
            rate_ci(d.success, d.success_ci95),
            d.spears_per_hour,
            d.mean_speed_m_per_s,
            100.0 * d.collateral,
            100.0 * d.harvested_damage,
        );
    }
    h.push_str("</table>\n");
    Ok(())
}

/// The metric plots, inlined.
fn html_plots(h: &mut String, plots: &[(String, PathBuf)]) -> Result<()> {
    h.push_str("<h2>Metrics against the varied parameters</h2>\n");
    if plots.is_empty() {
        h.push_str("<p>no numeric varied parameter.</p>\n");
    }
    for (title, path) in plots {
        let _ = writeln!(h, "<figure title=\"{}\">{}</figure>", html(title), inline_svg(path)?);
    }
    Ok(())
}

/// The table of the runs.
fn html_runs(h: &mut String, plan: &Plan, records: &[RunRecord], metrics: &[(&str, &str)]) {
    h.push_str("<h2>Runs</h2>\n<p>Also in <a href=\"summary.csv\">summary.csv</a>.</p>\n<table><tr><th>run</th><th>seed</th>");
    for p in &plan.varied {
        let _ = write!(h, "<th>{}</th>", html(p));
    }
    for (m, _) in metrics {
        let _ = write!(h, "<th>{}</th>", html(m));
    }
    h.push_str("<th>gates</th><th>error</th></tr>\n");
    for r in records {
        let _ = write!(h, "<tr><td>{}</td><td>{}</td>", r.run, r.seed);
        for p in &plan.varied {
            let _ = write!(h, "<td>{}</td>", html(&r.params.get(p).map(param_text).unwrap_or_default()));
        }
        for (m, _) in metrics {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_with_commas_and_quotes_are_quoted() {
        assert_eq!(csv_field("a"), "a");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
    }
}
