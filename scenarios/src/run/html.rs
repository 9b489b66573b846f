//! `report.html` of a run: one page with the summary and whether the economic bar is
//! cleared, the gates, the harvest, perception and timing figures, the plots, the
//! sampled frames' overlays and each spear's fate.

use std::fmt::Write as _;

use crate::Scenario;
use crate::closed_loop::Report;

/// HTML-escapes text.
#[must_use]
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn opt_mm(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |v| format!("{v:.2} mm"))
}

/// "90.9 % (10/11, 95 % CI 62–98 %)": a rate, its counts and its interval.
fn rate(k: usize, n: usize, v: f64, ci95: [f64; 2]) -> String {
    crate::stats::Rate { k, n, rate: v, ci95 }.text()
}

/// One row of a figures table.
fn row(k: &str, v: String) -> String {
    format!("<tr><td>{k}</td><td class=\"n\">{v}</td></tr>\n")
}

/// The page; `latency`: the latency histogram was written; `overlays`: (file, frame,
/// time) of each overlay.
#[must_use]
pub fn page(scenario: &Scenario, r: &Report, latency: bool, overlays: &[(String, u64, f64)]) -> String {
    let mut s = String::new();
    head(&mut s, scenario, r);
    gates(&mut s, scenario, r);
    harvest(&mut s, r);
    perception(&mut s, r);
    timing(&mut s, r);
    figures(&mut s, latency, overlays);
    spears(&mut s, r);
    s
}

/// The document head, the title and the summary lines.
fn head(s: &mut String, scenario: &Scenario, r: &Report) {
    let t = &r.timing;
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
}

/// Whether the scenario's gates passed, and which failed.
fn gates(s: &mut String, scenario: &Scenario, r: &Report) {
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
}

/// The harvest table.
fn harvest(s: &mut String, r: &Report) {
    let h = &r.harvest;
    s.push_str("<div class=\"cols\"><div><h2>Harvest</h2><table>\n");
    s.push_str(&row("success rate", rate(h.harvested, h.harvestable, h.success_rate, h.success_ci95)));
    s.push_str(&row("missed", h.missed.to_string()));
    for (loss, n) in h.losses.counts().into_iter().filter(|c| c.1 > 0) {
        s.push_str(&row(&format!("&nbsp;&nbsp;{}", loss.key().replace('_', " ")), n.to_string()));
    }
    let c = &h.collateral;
    s.push_str(&row("collateral damage", rate(c.damaged, c.non_target, h.collateral_damage_rate, h.collateral_damage_ci95)));
    if c.damaged > 0 {
        s.push_str(&row("&nbsp;&nbsp;severed / bent / touched", format!("{} / {} / {}", c.severed, c.bent, c.touched)));
    }
    s.push_str(&row("damage to harvested spears", rate(h.in_tray_damaged, h.in_tray, h.harvested_damage_rate, h.harvested_damage_ci95)));
    s.push_str(&row("throughput", format!("{:.2} spears/s", h.throughput_spears_per_s)));
    s.push_str(&row(
        "mean ground speed",
        format!("{:.2} m/s ({:.0} m of bed and {:.0} spears per hour)", h.mean_speed_m_per_s, h.bed_m_per_hour, h.spears_per_hour),
    ));
    s.push_str(&row("mean cycle time", format!("{:.0} ms", 1e3 * h.mean_cycle_time_s)));
    s.push_str(&row("cut-height error (RMS)", format!("{:.1} mm", h.cut_height_error_mm_rmse)));
}

/// The perception table, with the calibration's history.
fn perception(s: &mut String, r: &Report) {
    let p = &r.perception;
    s.push_str("</table></div><div><h2>Perception</h2><table>\n");
    s.push_str(&row("recall", rate(p.matched, p.harvestable, p.recall, p.recall_ci95)));
    s.push_str(&row("precision", format!("{} targets", rate(p.matched, p.targets, p.precision, p.precision_ci95))));
    s.push_str(&row("localisation RMSE", opt_mm(p.localisation_rmse_mm)));
    s.push_str(&row("height RMSE", opt_mm(p.height_rmse_mm)));
    s.push_str(&row("false tracks", format!("{} of {} valid tracks", p.false_tracks, p.valid_tracks)));
    s.push_str(&row("latency median / p99", format!("{:.1} / {:.1} ms", p.latency_ms_median, p.latency_ms_p99)));
    s.push_str(&row("frames (failed)", format!("{} ({})", p.frames, p.frames_failed)));
    if let Some(f) = &p.failures {
        // Where the missed spears were lost and what the false targets were (only the
        // non-zero counts, in pipeline order).
        let lost: Vec<String> = crate::perception_failures::STAGES
            .iter()
            .filter_map(|st| f.missed_by_stage.get(st).filter(|&&n| n > 0).map(|n| format!("{} {n}", st.replace('_', " "))))
            .collect();
        let lost = if lost.is_empty() { "–".to_owned() } else { lost.join(", ") };
        s.push_str(&row("missed spears lost at", esc(&lost)));
        let why: Vec<String> =
            f.hypotheses_lost_by_rejection.iter().filter(|(_, n)| **n > 0).map(|(k, n)| format!("{} {n}", k.replace('_', " "))).collect();
        if !why.is_empty() {
            s.push_str(&row("&nbsp;&nbsp;at the hypotheses, because", esc(&why.join(", "))));
        }
        let kinds: Vec<String> = f.false_by_kind.iter().filter(|(_, n)| **n > 0).map(|(k, n)| format!("{k} {n}")).collect();
        let kinds = if kinds.is_empty() { "–".to_owned() } else { kinds.join(", ") };
        s.push_str(&row("false targets", esc(&kinds)));
    }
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
}

/// The timing table.
fn timing(s: &mut String, r: &Report) {
    let t = &r.timing;
    s.push_str("</table></div><div><h2>Timing</h2><table>\n");
    if let Some(v) = t.render_ms_median {
        s.push_str(&row("render, median", format!("{v:.1} ms per three-camera frame")));
    }
    for (k, v) in &t.render_ms_median_by_part {
        s.push_str(&row(&format!("&nbsp;&nbsp;{}", esc(k)), format!("{v:.2} ms")));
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
    // Where the wall time went, largest first, with its share of the run's wall time.
    let mut parts: Vec<(&String, &f64)> = t.breakdown_s.iter().filter(|(_, v)| **v > 0.0).collect();
    parts.sort_by(|a, b| b.1.total_cmp(a.1));
    if !parts.is_empty() && t.wall_s > 0.0 {
        s.push_str(&row("wall time", format!("{:.1} s, of which", t.wall_s)));
        for (k, v) in parts {
            // Scoring and report writing come after the run, outside its wall time.
            let share = if matches!(k.as_str(), "scoring" | "report_writing") {
                "after the run".to_owned()
            } else {
                format!("{:.0} %", 100.0 * v / t.wall_s)
            };
            s.push_str(&row(&format!("&nbsp;&nbsp;{}", esc(k)), format!("{v:.2} s ({share})")));
        }
    }
}

/// The plots and the sampled frames' overlays.
fn figures(s: &mut String, latency: bool, overlays: &[(String, u64, f64)]) {
    s.push_str("</table></div></div>\n<h2>Plots</h2>\n<div class=\"grid\">\n");
    s.push_str("<figure><img src=\"success_along_bed.svg\" alt=\"success and recall along the bed\"><figcaption>Share of the harvestable spears in each half metre of bed that ended in a tray undamaged (success), and that a target matched within 15 mm (recall).</figcaption></figure>\n");
    s.push_str("<figure><img src=\"speed_along_bed.svg\" alt=\"ground speed along the bed\"><figcaption>The harvester's ground speed against the bed position under the robot (constant, or chosen by the adaptive speed control); ticks: the harvestable spears, green if harvested, red if not.</figcaption></figure>\n");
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
}

/// Each spear's fate, and the page's end.
fn spears(s: &mut String, r: &Report) {
    s.push_str("<h2>Spears</h2>\n<details><summary>Each spear's fate</summary><table>\n<tr><th>id</th><th>x (m)</th><th>y (m)</th><th>height (mm)</th><th>harvestable</th><th>detected</th><th>est. height (mm)</th><th>fate</th><th>damaged</th><th>loss</th></tr>\n");
    for f in &r.fates {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td class=\"n\">{:.3}</td><td class=\"n\">{:.3}</td><td class=\"n\">{:.0}</td><td>{}</td><td>{}</td><td class=\"n\">{}</td><td>{:?}</td><td>{}</td><td>{}</td></tr>",
            f.id,
            f.base_m[0],
            f.base_m[1],
            1e3 * f.height_m,
            if f.harvestable { "yes" } else { "" },
            if f.detected { "yes" } else { "" },
            f.estimated_height_m.map_or_else(String::new, |h| format!("{:.0}", 1e3 * h)),
            f.fate,
            if f.damaged { "yes" } else { "" },
            f.loss.map_or("", crate::losses::Loss::key)
        );
    }
    s.push_str("</table></details>\n<p class=\"sub\">Files: report.json, events.jsonl, the SVG plots and overlays/ next to this page.</p>\n</body></html>\n");
}
