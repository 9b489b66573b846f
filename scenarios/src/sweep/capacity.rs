//! The design study of a sweep that varies the harvester's capacity (`robot.count`,
//! `robot.mounts_m`, `tractor.speed_m_per_s`, `tractor.speed_control`, or `robot` and
//! `tractor` with inline tables of those keys): every pooled
//! point is a design, drawn in `capacity.svg` as spears per hour (harvested spears per
//! hour over the beds) against its success rate with the rate's 95 % Wilson interval,
//! the designs that clear the thesis's economic bar (success > 85 %, collateral and
//! harvested damage each <= 5 %, [`sim::outcome`]) filled, and the answer named: the
//! fastest design that clears the bar and harvests at least [`TARGET_SUCCESS`].

use std::path::Path;

use anyhow::Result;
use serde_json::Value;

use crate::sweep::plots::{axis, plot_err};
use crate::sweep::points::Point;

/// Success rate the design study asks for, fraction.
pub const TARGET_SUCCESS: f64 = 0.95;

/// The varied keys that make a sweep a design study.
/// (`robot` and `tractor`: an axis of inline tables of their keys).
pub const DESIGN_KEYS: [&str; 6] = ["robot", "robot.count", "robot.mounts_m", "tractor", "tractor.speed_m_per_s", "tractor.speed_control"];

/// Whether a sweep varying `varied` is a design study.
#[must_use]
pub fn is_design_study(varied: &[String]) -> bool {
    varied.iter().any(|k| DESIGN_KEYS.contains(&k.as_str()))
}

/// One design: a pooled point with the figures the study compares.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// The point's key.
    pub key: String,
    /// A short label: robots and ground speed, e.g. `2 × 1.5 m/s` or `1 × adaptive`.
    pub label: String,
    /// Robots (`robot.count` of the point; `None` when the sweep does not vary it).
    pub robots: Option<u64>,
    /// Pooled success rate, fraction, and its 95 % Wilson interval.
    pub success: f64,
    /// 95 % Wilson interval of `success`.
    pub success_ci95: [f64; 2],
    /// Harvestable spears behind `success`.
    pub harvestable: usize,
    /// Pooled collateral damage rate, fraction.
    pub collateral: f64,
    /// Pooled harvested damage rate, fraction.
    pub harvested_damage: f64,
    /// Harvested spears per hour over the beds.
    pub spears_per_hour: f64,
    /// Bed length over the time over the beds, m/s.
    pub mean_speed_m_per_s: f64,
    /// Whether the pooled figures clear the economic bar.
    pub bar: bool,
}

impl Design {
    /// `x.x % [lo–hi]` of the success rate.
    fn success_text(&self) -> String {
        format!("{:.1} % [{:.1}–{:.1}]", 100.0 * self.success, 100.0 * self.success_ci95[0], 100.0 * self.success_ci95[1])
    }
}

/// The varied parameters by dotted key, inline tables (`tractor = {speed_m_per_s = 2}`)
/// flattened.
fn flat_params(params: &serde_json::Map<String, Value>) -> serde_json::Map<String, Value> {
    fn add(prefix: &str, v: &Value, out: &mut serde_json::Map<String, Value>) {
        match v {
            Value::Object(o) => o.iter().for_each(|(k, v)| add(&format!("{prefix}.{k}"), v, out)),
            v => {
                out.insert(prefix.to_owned(), v.clone());
            }
        }
    }
    let mut out = serde_json::Map::new();
    params.iter().for_each(|(k, v)| add(k, v, &mut out));
    out
}

/// The ground speed of a point as a label: `adaptive`, or the constant speed in m/s.
fn speed_label(params: &serde_json::Map<String, Value>) -> Option<String> {
    if params.get("tractor.speed_control").and_then(Value::as_str) == Some("adaptive") {
        // Any other adaptive setting the point varies, e.g. `adaptive, unseen 1.7 m/s`.
        let extra: Vec<String> = params
            .iter()
            .filter_map(|(k, v)| {
                let name = k.strip_prefix("tractor.speed_")?;
                (name != "control" && name != "m_per_s")
                    .then(|| format!("{} {}", name.trim_end_matches("_m_per_s").trim_end_matches("_m_per_s2"), value_text(v)))
            })
            .collect();
        return Some(if extra.is_empty() { "adaptive".into() } else { format!("adaptive, {}", extra.join(", ")) });
    }
    params.get("tractor.speed_m_per_s").and_then(Value::as_f64).map(|v| format!("{v} m/s"))
}

fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// The designs of a sweep's pooled points: the points with runs and a time over the
/// beds (runs recorded before `harvest.over_bed_s` existed have none).
#[must_use]
pub fn designs(points: &[Point]) -> Vec<Design> {
    points
        .iter()
        .filter(|p| p.seeds > 0)
        .filter_map(|p| {
            let h = &p.harvest;
            let params = flat_params(&p.params);
            let robots = params.get("robot.count").and_then(Value::as_u64);
            let label = match (robots, speed_label(&params)) {
                (Some(r), Some(s)) => format!("{r} × {s}"),
                (None, Some(s)) => s,
                (Some(r), None) => format!("{r} robot{}", if r == 1 { "" } else { "s" }),
                (None, None) => p.key.clone(),
            };
            // A swing allowed to touch neighbours is another design.
            let label = match params.get("robot.swing.max_predicted_contacts").and_then(Value::as_u64) {
                Some(n) if n > 0 => format!("{label}, touches ≤ {n}"),
                _ => label,
            };
            Some(Design {
                key: p.key.clone(),
                label,
                robots,
                success: h.success_rate,
                success_ci95: h.success_ci95,
                harvestable: h.harvestable,
                collateral: h.collateral_damage_rate,
                harvested_damage: h.harvested_damage_rate,
                spears_per_hour: h.spears_per_hour?,
                mean_speed_m_per_s: h.mean_speed_m_per_s?,
                bar: p.economic_bar_cleared,
            })
        })
        .collect()
}

/// The index of the answer: the fastest (most spears per hour) design that clears the
/// economic bar and harvests at least [`TARGET_SUCCESS`] (ties go to the first).
#[must_use]
pub fn answer(designs: &[Design]) -> Option<usize> {
    fastest(designs, |d| d.bar && d.success >= TARGET_SUCCESS)
}

/// The first kept design with the largest `score`.
fn first_max(designs: &[Design], keep: impl Fn(&Design) -> bool, score: impl Fn(&Design) -> f64) -> Option<usize> {
    designs.iter().enumerate().filter(|(_, d)| keep(d)).fold(None, |best: Option<usize>, (i, d)| match best {
        Some(b) if score(&designs[b]) >= score(d) => Some(b),
        _ => Some(i),
    })
}

fn fastest(designs: &[Design], keep: impl Fn(&Design) -> bool) -> Option<usize> {
    first_max(designs, keep, |d| d.spears_per_hour)
}

fn most_successful(designs: &[Design], keep: impl Fn(&Design) -> bool) -> Option<usize> {
    first_max(designs, keep, |d| d.success)
}

/// Whether a design's damage rates are within the economic bar's limits.
fn within_damage_limits(d: &Design) -> bool {
    d.collateral <= sim::outcome::BAR_COLLATERAL && d.harvested_damage <= sim::outcome::BAR_HARVESTED_DAMAGE
}

/// The study's answer: the fastest design harvesting at least 95 % within the damage
/// limits (with its interval, and a warning when the interval reaches below 95 %).
/// Without one: the fastest design that harvests 95 % at a higher damage rate, the
/// most successful design within the damage limits (and whether it clears the bar),
/// and the fastest within them whose success interval overlaps that one's (not
/// resolved from it at these seeds).
#[must_use]
pub fn verdict(designs: &[Design]) -> String {
    let pct = |v: f64| 100.0 * v;
    if let Some(i) = answer(designs) {
        let d = &designs[i];
        let mut text = format!(
            "the fastest design that harvests ≥ {:.0} % within the damage limits: {} (success {}, {:.0} spears/h, mean speed {:.2} m/s, \
             collateral {:.1} %, harvested damage {:.1} %)",
            pct(TARGET_SUCCESS),
            d.label,
            d.success_text(),
            d.spears_per_hour,
            d.mean_speed_m_per_s,
            pct(d.collateral),
            pct(d.harvested_damage)
        );
        if d.success_ci95[0] < TARGET_SUCCESS {
            text.push_str(&format!(
                "; its interval reaches below {:.0} %, so more seeds would be needed to be sure of it",
                pct(TARGET_SUCCESS)
            ));
        }
        return text;
    }
    let mut parts = vec![format!("no design harvests {:.0} % within the damage limits", pct(TARGET_SUCCESS))];
    if let Some(f) = fastest(designs, |d| d.success >= TARGET_SUCCESS) {
        let d = &designs[f];
        parts.push(format!(
            "{} does (success {}, {:.0} spears/h) at {:.1} % collateral and {:.1} % harvested damage",
            d.label,
            d.success_text(),
            d.spears_per_hour,
            pct(d.collateral),
            pct(d.harvested_damage)
        ));
    }
    let best = most_successful(designs, within_damage_limits);
    match best {
        None => {
            parts.push("no design keeps both damage rates within the limits".into());
            if let Some(d) = most_successful(designs, |_| true).map(|m| &designs[m]) {
                parts.push(format!(
                    "the most successful is {} (success {}, {:.0} spears/h, {:.1} % collateral)",
                    d.label,
                    d.success_text(),
                    d.spears_per_hour,
                    pct(d.collateral)
                ));
            }
        }
        Some(b) => {
            let d = &designs[b];
            parts.push(format!(
                "within them the most successful is {} (success {}, {:.0} spears/h{})",
                d.label,
                d.success_text(),
                d.spears_per_hour,
                if d.bar { "" } else { "; below the economic bar" }
            ));
            let ci = d.success_ci95;
            if let Some(f) = fastest(designs, |x| within_damage_limits(x) && crate::stats::overlaps(x.success_ci95, ci)).filter(|&f| f != b)
            {
                let x = &designs[f];
                parts.push(format!(
                    "{} is faster with an overlapping interval: {} at {:.0} spears/h",
                    x.label,
                    x.success_text(),
                    x.spears_per_hour
                ));
            }
        }
    }
    parts.join("; ")
}

/// Draws `capacity.svg`: success (with its interval) against spears per hour, one
/// colour per robot count, bar-clearing designs filled and named, the designs on the
/// front (none both faster and more successful) named, the 95 % target and the 85 % bar as lines,
/// the answer ringed.
///
/// # Errors
/// The plot cannot be written.
pub fn draw(designs: &[Design], path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    // Success from a little below the lowest interval up to 100 %.
    let lowest = designs.iter().map(|d| d.success_ci95[0]).fold(sim::outcome::BAR_SUCCESS, f64::min);
    let y = (lowest - 0.05).max(0.0)..1.0;
    let x = axis(designs.iter().map(|d| d.spears_per_hour).chain([0.0]), false);
    // Room on the right for the names.
    let x = 0.0_f64.max(x.start)..x.end * 1.15;
    // Only the designs on the front (no other both faster and more successful) and those
    // that clear the bar are named.
    let front = crate::sweep::pareto::pareto_front(&designs.iter().map(|d| (d.spears_per_hour, d.success)).collect::<Vec<_>>());
    let mut chart = ChartBuilder::on(&root)
        .caption("design study: harvest rate vs success (pooled per design)", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(x.clone(), y)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("harvested spears per hour over the beds")
        .y_desc("success rate (bars: 95 % Wilson interval)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(plot_err)?;
    let grey = RGBColor(120, 120, 120);
    for (level, text, style) in [
        (TARGET_SUCCESS, format!("{:.0} % target", 100.0 * TARGET_SUCCESS), GREEN.stroke_width(1)),
        (sim::outcome::BAR_SUCCESS, "economic bar (success)".to_owned(), RED.stroke_width(1)),
    ] {
        chart
            .draw_series(DashedLineSeries::new([(x.start, level), (x.end, level)], 6, 4, style))
            .map_err(plot_err)?
            .label(text)
            .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 20, py)], style));
    }
    let mut counts: Vec<Option<u64>> = designs.iter().map(|d| d.robots).collect();
    counts.sort_unstable();
    counts.dedup();
    for (ci, robots) in counts.iter().enumerate() {
        let colour = [RGBColor(200, 30, 30), RGBColor(30, 140, 30), RGBColor(30, 70, 200), RGBColor(0, 0, 0)][ci.min(3)].to_rgba();
        let mine: Vec<&Design> = designs.iter().filter(|d| d.robots == *robots).collect();
        chart
            .draw_series(
                mine.iter().map(|d| {
                    PathElement::new(vec![(d.spears_per_hour, d.success_ci95[0]), (d.spears_per_hour, d.success_ci95[1])], colour)
                }),
            )
            .map_err(plot_err)?;
        let name = robots.map_or_else(|| "designs".to_owned(), |r| format!("{r} robot{}", if r == 1 { "" } else { "s" }));
        chart
            .draw_series(mine.iter().map(|d| {
                let style = if d.bar { colour.filled() } else { colour.stroke_width(2) };
                Circle::new((d.spears_per_hour, d.success), 5, style)
            }))
            .map_err(plot_err)?
            .label(format!("{name} (filled: clears the economic bar)"))
            .legend(move |(px, py)| Circle::new((px + 10, py), 5, colour.filled()));
        chart
            .draw_series(designs.iter().enumerate().filter(|(i, d)| d.robots == *robots && (front.contains(i) || d.bar)).map(|(_, d)| {
                Text::new(
                    d.label.clone(),
                    (d.spears_per_hour + 0.012 * x.end, d.success + 0.004),
                    ("sans-serif", 11).into_font().color(&grey),
                )
            }))
            .map_err(plot_err)?;
    }
    if let Some(i) = answer(designs) {
        let d = &designs[i];
        chart
            .draw_series([Circle::new((d.spears_per_hour, d.success), 11, BLACK.stroke_width(2))])
            .map_err(plot_err)?
            .label(format!("answer: {}", d.label))
            .legend(|(px, py)| Circle::new((px + 10, py), 6, BLACK.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::sweep::points::pool_point;

    /// A design point: `robots` robots at `speed` (a number: constant m/s; a string:
    /// the speed control), `k` of `n` harvested, `c` of 100 non-targets damaged, `t` s
    /// over a 5 m bed.
    fn point(robots: u64, speed: Value, k: usize, n: usize, c: usize, t: f64) -> Point {
        let report = serde_json::json!({
            "spears": {"total": n + 100, "harvestable": n},
            "harvest": {"harvested": k, "in_tray": k, "in_tray_damaged": 0, "collateral": {"non_target": 100, "damaged": c},
                        "mean_speed_m_per_s": 5.0 / t, "over_bed_s": t},
        });
        let mut params = serde_json::Map::new();
        params.insert("robot.count".into(), robots.into());
        match speed {
            Value::String(s) => params.insert("tractor".into(), serde_json::json!({ "speed_control": s })),
            v => params.insert("tractor.speed_m_per_s".into(), v),
        };
        pool_point(format!("robot.count={robots}"), params, 0, &[&report])
    }

    #[test]
    fn the_answer_is_the_fastest_design_at_95_percent_within_the_damage_limits() {
        let pts = [
            // 90 % at 1 m/s: clears the bar, under the target.
            point(1, 1.0.into(), 90, 100, 0, 5.0),
            // 97 % at 2 m/s with 2 robots, 3 % collateral: within the limits.
            point(2, 2.0.into(), 97, 100, 3, 2.5),
            // 99 % at 2.5 m/s but 10 % collateral: faster and more successful, not within.
            point(3, 2.5.into(), 99, 100, 10, 2.0),
            // 96 % adaptive, slower than the 2-robot design.
            point(1, Value::String("adaptive".into()), 96, 100, 0, 6.0),
        ];
        let d = designs(&pts);
        assert_eq!(d.iter().map(|d| d.label.as_str()).collect::<Vec<_>>(), ["1 × 1 m/s", "2 × 2 m/s", "3 × 2.5 m/s", "1 × adaptive"]);
        // 97 harvested in 2.5 s: 97 * 3600 / 2.5 = 139680 spears/h.
        assert!((d[1].spears_per_hour - 139_680.0).abs() < 1e-6, "{}", d[1].spears_per_hour);
        assert_eq!(d.iter().map(|d| d.bar).collect::<Vec<_>>(), [true, true, false, true]);
        assert_eq!(answer(&d), Some(1));
        let v = verdict(&d);
        assert!(v.contains("within the damage limits: 2 × 2 m/s (success 97.0 %") && v.contains("139680 spears/h"), "{v}");
        // 97 of 100 has an interval reaching below 95 %: the verdict says so.
        assert!(v.contains("interval reaches below 95 %"), "{v}");
        // Without it, the adaptive design is the only one at 95 %.
        let without: Vec<Design> = d.iter().filter(|x| x.label != "2 × 2 m/s").cloned().collect();
        let mut tuned = point(2, Value::String("adaptive".into()), 90, 100, 0, 5.0);
        tuned.params.insert("tractor".into(), serde_json::json!({"speed_control": "adaptive", "speed_unseen_m_per_s": 1.7}));
        assert_eq!(designs(&[tuned.clone()])[0].label, "2 × adaptive, unseen 1.7");
        tuned.params.insert("robot.swing.max_predicted_contacts".into(), 1.into());
        assert_eq!(designs(&[tuned])[0].label, "2 × adaptive, unseen 1.7, touches ≤ 1");
        assert!(verdict(&without).contains(": 1 × adaptive ("), "{}", verdict(&without));
        // Nothing at 95 % within the limits: the one at 95 % with more damage, the most
        // successful within them and the faster one as good within the intervals.
        let none = verdict(&[d[0].clone(), d[2].clone()]);
        assert!(none.starts_with("no design harvests 95 % within the damage limits; 3 × 2.5 m/s does (success 99.0 %"), "{none}");
        assert!(none.contains("at 10.0 % collateral"), "{none}");
        assert!(none.contains("within them the most successful is 1 × 1 m/s"), "{none}");
        let two =
            designs(&[point(1, 1.0.into(), 90, 100, 0, 5.0), point(2, 2.0.into(), 88, 100, 0, 2.5), point(3, 2.5.into(), 60, 100, 0, 2.0)]);
        let v = verdict(&two);
        assert!(
            v.contains("most successful is 1 × 1 m/s (success 90.0 %") && v.contains("2 × 2 m/s is faster with an overlapping interval"),
            "{v}"
        );
        assert!(!v.contains("3 × 2.5"), "60 % is not within 90 %'s interval: {v}");
        let low = verdict(&designs(&[point(1, 1.0.into(), 70, 100, 0, 5.0)]));
        assert!(low.contains("below the economic bar"), "{low}");
        let v = verdict(&d[2..3]);
        assert!(v.contains("no design keeps both damage rates within the limits; the most successful is 3 × 2.5 m/s"), "{v}");
    }

    #[test]
    fn the_plot_is_written_and_design_keys_are_recognised() {
        let d = designs(&[point(1, 1.0.into(), 90, 100, 0, 5.0), point(2, 2.0.into(), 97, 100, 3, 2.5)]);
        let dir = std::env::temp_dir().join(format!("capacity_plot_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("capacity.svg");
        draw(&d, &path).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(svg.contains("answer: 2 × 2 m/s") && svg.contains("95 % target"), "{svg}");
        assert!(is_design_study(&["robot.count".into()]));
        assert!(!is_design_study(&["pipeline.threshold".into()]));
    }
}
