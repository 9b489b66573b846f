//! The files a run writes for people: plots (SVG), overlays of sampled frames (PNG, in
//! the style of thesis figure 4.12: the ground-plane probability map with hypotheses,
//! tracks and targets above the three camera views) and `report.html`, one page that
//! links them with the summary and whether the economic bar is cleared.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;

use crate::Scenario;
use crate::run_cmd::{Report, RunResult};

/// Bin width of the along-the-bed plot, m.
const PLOT_BIN_M: f64 = 0.5;

fn pe<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plot: {e}")
}

/// Writes the plots, the overlays and report.html into `out`.
///
/// # Errors
/// A file that cannot be written (named in the error).
pub fn write(scenario: &Scenario, result: &RunResult, out: &Path) -> Result<()> {
    let report = &result.report;
    let path = out.join("success_along_bed.svg");
    plot_along_bed(report, f64::from(scenario.bed.length_m), &path).with_context(|| format!("cannot write {}", path.display()))?;
    let path = out.join("height_estimates.svg");
    plot_heights(report, scenario, &path).with_context(|| format!("cannot write {}", path.display()))?;
    let latency = !result.log.step_ms.is_empty();
    if latency {
        let path = out.join("latency_histogram.svg");
        plot_latency(&result.log.step_ms, &path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let mut overlays = Vec::new();
    if !result.log.overlays.is_empty() {
        let dir = out.join("overlays");
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for o in &result.log.overlays {
            let name = format!("overlays/frame_{:06}.png", o.frame);
            let path = out.join(&name);
            o.image.save(&path).with_context(|| format!("cannot write {}", path.display()))?;
            overlays.push((name, o.frame, o.t_s));
        }
    }
    let path = out.join("report.html");
    std::fs::write(&path, html(scenario, report, latency, &overlays)).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Success rate and recall per half metre of bed (harvestable spears binned by x).
fn plot_along_bed(report: &Report, length_m: f64, path: &Path) -> Result<()> {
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

/// Estimated against true height of every detected spear, with the harvest window.
fn plot_heights(report: &Report, scenario: &Scenario, path: &Path) -> Result<()> {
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
fn plot_latency(step_ms: &[f64], path: &Path) -> Result<()> {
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

/// HTML-escapes text.
#[must_use]
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn pct(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

fn opt_mm(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |v| format!("{v:.2} mm"))
}

fn html(scenario: &Scenario, r: &Report, latency: bool, overlays: &[(String, u64, f64)]) -> String {
    let h = &r.harvest;
    let p = &r.perception;
    let t = &r.timing;
    let mut s = String::new();
    let bar = if r.economic_bar_cleared {
        "<span class=\"ok\">economic bar cleared</span>"
    } else {
        "<span class=\"bad\">economic bar not cleared</span>"
    };
    let _ = write!(
        s,
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>harvest-twin: {name}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }}
h1 {{ margin-bottom: 0.2em; }} .sub {{ color: #666; margin-top: 0; }}
.ok {{ background: #2e7d32; color: white; padding: 0.2em 0.6em; border-radius: 4px; }}
.bad {{ background: #c62828; color: white; padding: 0.2em 0.6em; border-radius: 4px; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
td, th {{ border-bottom: 1px solid #ddd; padding: 0.25em 0.8em; text-align: left; }}
td.n {{ text-align: right; font-variant-numeric: tabular-nums; }}
.grid {{ display: flex; flex-wrap: wrap; gap: 1em; }}
.cols {{ display: flex; gap: 3em; flex-wrap: wrap; }}
img {{ max-width: 100%; border: 1px solid #eee; }}
figure {{ margin: 0 0 1em; }} figcaption {{ color: #555; font-size: 0.9em; }}
</style></head><body>
<h1>{name}</h1>
<p class="sub">{desc}<br>seed {seed} · targets from <b>{source}</b> · {spears} spears, {harv} harvestable · {sim:.1} s simulated in {wall:.1} s (real-time factor {rtf:.2})</p>
<p>{bar} <span style="color:#555">(thesis §3.2.1: success &gt; 85 %, collateral damage ≤ 5 %, damage to harvested spears ≤ 5 %)</span></p>
"#,
        name = esc(&r.scenario),
        desc = esc(&scenario.description),
        seed = r.seed,
        source = esc(&r.targets_source),
        spears = r.spears.total,
        harv = r.spears.harvestable,
        sim = t.sim_s,
        wall = t.wall_s,
        rtf = t.real_time_factor,
    );
    if !scenario.gate.is_empty() {
        if r.gates_failed.is_empty() {
            s.push_str("<p><span class=\"ok\">all gates passed</span></p>\n");
        } else {
            s.push_str("<p><span class=\"bad\">gates failed</span></p><ul>\n");
            for g in &r.gates_failed {
                let _ = writeln!(s, "<li>{}</li>", esc(g));
            }
            s.push_str("</ul>\n");
        }
    }
    let row = |k: &str, v: String| format!("<tr><td>{k}</td><td class=\"n\">{v}</td></tr>\n");
    s.push_str("<div class=\"cols\"><div><h2>Harvest</h2><table>\n");
    s.push_str(&row("success rate", format!("{} ({} of {})", pct(h.success_rate), h.harvested, r.spears.harvestable)));
    s.push_str(&row("missed", h.missed.to_string()));
    s.push_str(&row("collateral damage", pct(h.collateral_damage_rate)));
    s.push_str(&row("damage to harvested spears", pct(h.harvested_damage_rate)));
    s.push_str(&row("throughput", format!("{:.2} spears/s", h.throughput_spears_per_s)));
    s.push_str(&row("mean cycle time", format!("{:.0} ms", 1e3 * h.mean_cycle_time_s)));
    s.push_str(&row("cut-height error (RMS)", format!("{:.1} mm", h.cut_height_error_mm_rmse)));
    s.push_str("</table></div><div><h2>Perception</h2><table>\n");
    s.push_str(&row("recall", format!("{} ({} of {})", pct(p.recall), p.matched, p.harvestable)));
    s.push_str(&row("precision", format!("{} ({} of {} targets)", pct(p.precision), p.matched, p.targets)));
    s.push_str(&row("localisation RMSE", opt_mm(p.localisation_rmse_mm)));
    s.push_str(&row("height RMSE", opt_mm(p.height_rmse_mm)));
    s.push_str(&row("false tracks", format!("{} of {} valid tracks", p.false_tracks, p.valid_tracks)));
    s.push_str(&row("latency median / p99", format!("{:.1} / {:.1} ms", p.latency_ms_median, p.latency_ms_p99)));
    s.push_str(&row("frames (failed)", format!("{} ({})", p.frames, p.frames_failed)));
    let c = &r.calibration;
    s.push_str(&row("calibration", esc(&c.source)));
    if let (Some(a), Some(b)) = (&c.error_initial, &c.error_final) {
        let ok = c.updates.iter().filter(|u| u.error.is_none()).count();
        s.push_str(&row("&nbsp;&nbsp;updates (failed)", format!("{} ({})", c.updates.len(), c.updates.len() - ok)));
        s.push_str(&row(
            "&nbsp;&nbsp;rotation error, start → end",
            format!("{:.2}° → {:.2}°", a.relative_rotation_deg, b.relative_rotation_deg),
        ));
        s.push_str(&row(
            "&nbsp;&nbsp;translation error, start → end",
            format!("{:.1} → {:.1} mm", 1e3 * a.relative_translation_m, 1e3 * b.relative_translation_m),
        ));
        s.push_str(&row("&nbsp;&nbsp;height error, start → end", format!("{:.1} → {:.1} mm", 1e3 * a.height_m, 1e3 * b.height_m)));
        s.push_str(&row("&nbsp;&nbsp;ground-normal error, start → end", format!("{:.2}° → {:.2}°", a.normal_deg, b.normal_deg)));
    }
    s.push_str("</table></div><div><h2>Timing</h2><table>\n");
    if let Some(v) = t.render_ms_median {
        s.push_str(&row("render, median", format!("{v:.1} ms per three-camera frame")));
    }
    if let Some(v) = t.pipeline_ms_median {
        s.push_str(&row("pipeline, median", format!("{v:.1} ms per timestep")));
    }
    for (k, v) in &t.pipeline_stage_ms_median {
        s.push_str(&row(&format!("&nbsp;&nbsp;{}", esc(k)), format!("{v:.2} ms")));
    }
    if let Some(a) = &t.adapter {
        s.push_str(&row("adapter", esc(a)));
    }
    s.push_str("</table></div></div>\n<h2>Plots</h2>\n<div class=\"grid\">\n");
    s.push_str("<figure><img src=\"success_along_bed.svg\" alt=\"success and recall along the bed\"><figcaption>Share of the harvestable spears in each half metre of bed that ended in a tray undamaged (success), and that a target matched within 15 mm (recall).</figcaption></figure>\n");
    s.push_str("<figure><img src=\"height_estimates.svg\" alt=\"estimated vs true height\"><figcaption>Height of each matched target against the spear's true height; blue: harvestable, red: not; red lines: the harvest window.</figcaption></figure>\n");
    if latency {
        s.push_str("<figure><img src=\"latency_histogram.svg\" alt=\"latency histogram\"><figcaption>Wall time of each pipeline timestep (three cameras).</figcaption></figure>\n");
    }
    s.push_str("</div>\n");
    if !overlays.is_empty() {
        s.push_str("<h2>Sampled frames</h2>\n<p>Ground-plane probability map (1 px = 1 mm) with the hypotheses, tracks and harvest targets, above the three camera views with the targets projected (thesis figure 4.12).</p>\n");
        for (name, frame, t_s) in overlays {
            let _ = writeln!(
                s,
                "<figure><img src=\"{name}\" alt=\"frame {frame}\"><figcaption>frame {frame}, t = {t_s:.2} s</figcaption></figure>"
            );
        }
    }
    s.push_str("<h2>Spears</h2>\n<details><summary>Each spear's fate</summary><table>\n<tr><th>id</th><th>x (m)</th><th>y (m)</th><th>height (mm)</th><th>harvestable</th><th>detected</th><th>est. height (mm)</th><th>fate</th><th>damaged</th></tr>\n");
    for f in &r.fates {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td class=\"n\">{:.3}</td><td class=\"n\">{:.3}</td><td class=\"n\">{:.0}</td><td>{}</td><td>{}</td><td class=\"n\">{}</td><td>{:?}</td><td>{}</td></tr>",
            f.id,
            f.base_m[0],
            f.base_m[1],
            1e3 * f.height_m,
            if f.harvestable { "yes" } else { "" },
            if f.detected { "yes" } else { "" },
            f.estimated_height_m.map_or_else(String::new, |h| format!("{:.0}", 1e3 * h)),
            f.fate,
            if f.damaged { "yes" } else { "" }
        );
    }
    s.push_str("</table></details>\n<p class=\"sub\">Files: report.json, events.jsonl, the SVG plots and overlays/ next to this page.</p>\n</body></html>\n");
    s
}
