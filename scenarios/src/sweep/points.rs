//! Pooled figures of a sweep's parameter points (docs/design.md §6.7): `points.json`
//! and `points.csv`, one entry per point of the grid pooling all of its seeds.
//!
//! Counts are summed over the point's runs and every rate is recomputed from the
//! pooled counts (never a mean of per-run rates), with its 95 % Wilson interval; the
//! RMSEs are pooled over all matched pairs (each run's RMSE weighted by its number of
//! matches); the loss breakdowns are summed. Failed runs are counted in `runs_failed`
//! and contribute nothing else.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::losses::Losses;
use crate::stats::{pooled_rmse, wilson95};

/// One pooled parameter point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// `key=value` of every varied parameter (the run key without its seed).
    pub key: String,
    /// The varied parameters.
    pub params: serde_json::Map<String, Value>,
    /// Seeds run successfully at this point.
    pub seeds: usize,
    /// Runs of this point that failed (error or panic).
    pub runs_failed: usize,
    /// Spears on the beds of the successful runs.
    pub spears: usize,
    /// Pooled harvest figures.
    pub harvest: PooledHarvest,
    /// Pooled perception figures.
    pub perception: PooledPerception,
    /// Whether the pooled figures clear the economic bar.
    pub economic_bar_cleared: bool,
    /// The sweep's gates that the pooled figures fail (with `gate_on = "pooled"`).
    pub gates_failed: Vec<String>,
}

/// Pooled harvest figures of a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PooledHarvest {
    /// Harvestable spears.
    pub harvestable: usize,
    /// Harvested (in a tray, undamaged).
    pub harvested: usize,
    /// harvested / harvestable.
    pub success_rate: f64,
    /// 95 % Wilson interval of the success rate.
    pub success_ci95: [f64; 2],
    /// Non-target spears.
    pub non_target: usize,
    /// Non-target spears touched, cut or damaged.
    pub collateral_damaged: usize,
    /// collateral_damaged / non_target.
    pub collateral_damage_rate: f64,
    /// 95 % Wilson interval of the collateral damage rate.
    pub collateral_damage_ci95: [f64; 2],
    /// Spears in a tray.
    pub in_tray: usize,
    /// Damaged spears in a tray.
    pub in_tray_damaged: usize,
    /// in_tray_damaged / in_tray.
    pub harvested_damage_rate: f64,
    /// 95 % Wilson interval of the harvested damage rate.
    pub harvested_damage_ci95: [f64; 2],
    /// Mean of the runs' throughputs, spears/s.
    pub throughput_spears_per_s: f64,
    /// Bed length over the time the rig took over the beds, summed over the runs, m/s
    /// (`null` for runs recorded before the figure existed).
    #[serde(default)]
    pub mean_speed_m_per_s: Option<f64>,
    /// Harvested spears per hour of that time.
    #[serde(default)]
    pub spears_per_hour: Option<f64>,
    /// The loss breakdown, summed.
    pub losses: Losses,
    /// Harvestable spears the offline optimum could cut, summed (`null` unless every
    /// run searched it: `run.optimum`).
    #[serde(default)]
    pub optimum_cuttable: Option<usize>,
    /// Whether every run's optimum is exact (`false`: some are upper bounds).
    #[serde(default)]
    pub optimum_exact: Option<bool>,
    /// harvested / optimum_cuttable (1 when nothing is cuttable).
    #[serde(default)]
    pub scheduler_efficiency: Option<f64>,
}

/// Pooled perception figures of a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PooledPerception {
    /// Harvestable spears.
    pub harvestable: usize,
    /// Targets matched to a harvestable spear.
    pub matched: usize,
    /// Targets issued.
    pub targets: usize,
    /// matched / harvestable.
    pub recall: f64,
    /// 95 % Wilson interval of the recall.
    pub recall_ci95: [f64; 2],
    /// matched / targets.
    pub precision: f64,
    /// 95 % Wilson interval of the precision.
    pub precision_ci95: [f64; 2],
    /// RMS localisation error over all matched pairs, mm (null without a match).
    pub localisation_rmse_mm: Option<f64>,
    /// RMS height error over all matched pairs, mm (null without a match).
    pub height_rmse_mm: Option<f64>,
    /// Valid tracks far from every spear.
    pub false_tracks: usize,
    /// The largest of the runs' 99th-percentile latencies, ms.
    pub latency_ms_p99: f64,
    /// Missed harvestable spears per stage that lost them, summed over the runs'
    /// `perception.failures` (empty for the oracle; `crate::perception_failures`).
    #[serde(default)]
    pub missed_by_stage: BTreeMap<String, usize>,
    /// Missed harvestable spears per situation, summed.
    #[serde(default)]
    pub missed_by_situation: BTreeMap<String, usize>,
    /// False targets per kind, summed.
    #[serde(default)]
    pub false_by_kind: BTreeMap<String, usize>,
    /// Spears lost at the hypotheses, by the main rejection there, summed.
    #[serde(default)]
    pub hypotheses_lost_by_rejection: BTreeMap<String, usize>,
}

/// Adds the counts of the object at `path` of `report` into `into`.
fn add_counts(report: &Value, path: &str, into: &mut BTreeMap<String, usize>) {
    if let Some(o) = crate::gate::lookup(report, path).and_then(Value::as_object) {
        for (k, v) in o {
            *into.entry(k.clone()).or_default() += v.as_u64().map_or(0, |n| n as usize);
        }
    }
}

fn count(v: &Value, path: &str) -> usize {
    crate::gate::lookup(v, path).and_then(Value::as_u64).map_or(0, |n| n as usize)
}

fn number(v: &Value, path: &str) -> Option<f64> {
    crate::gate::lookup(v, path).and_then(Value::as_f64)
}

fn ratio(k: usize, n: usize, empty: f64) -> f64 {
    if n == 0 { empty } else { k as f64 / n as f64 }
}

/// The point key of a run's parameters: the run key without its seed.
#[must_use]
pub fn point_key(params: &serde_json::Map<String, Value>, order: &[String]) -> String {
    order
        .iter()
        .filter_map(|k| params.get(k).map(|v| format!("{k}={}", serde_json::to_string(v).unwrap_or_default())))
        .collect::<Vec<_>>()
        .join(",")
}

/// A run's contribution to its point.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    harvestable: usize,
    harvested: usize,
    non_target: usize,
    collateral: usize,
    in_tray: usize,
    in_tray_damaged: usize,
    throughput: f64,
    /// Bed metres and seconds over the beds, of the runs that report them.
    over_bed: (f64, f64, usize),
    p_harvestable: usize,
    matched: usize,
    targets: usize,
    false_tracks: usize,
    p99: f64,
}

/// Pools the records of a sweep by parameter point, in the order the points first
/// appear in `records` (run order). `varied` is the sweep's varied keys in `[[vary]]`
/// order (the point key's order).
#[must_use]
pub fn pool(records: &[(serde_json::Map<String, Value>, Option<&Value>)], varied: &[String]) -> Vec<Point> {
    let mut order: Vec<String> = Vec::new();
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, (params, _)) in records.iter().enumerate() {
        let key = point_key(params, varied);
        if !groups.contains_key(&key) {
            order.push(key.clone());
        }
        groups.entry(key).or_default().push(i);
    }
    order
        .into_iter()
        .map(|key| {
            let idx = &groups[&key];
            let reports: Vec<&Value> = idx.iter().filter_map(|&i| records[i].1).collect();
            pool_point(key, records[idx[0]].0.clone(), idx.len() - reports.len(), &reports)
        })
        .collect()
}

/// Pools the reports of one point (`runs_failed` runs of it failed).
#[must_use]
pub fn pool_point(key: String, params: serde_json::Map<String, Value>, runs_failed: usize, reports: &[&Value]) -> Point {
    let mut s = Sums::default();
    let mut losses = Losses::default();
    let (mut loc, mut height) = (Vec::new(), Vec::new());
    let mut spears = 0;
    let (mut by_stage, mut by_situation, mut by_kind, mut by_rejection) =
        (BTreeMap::new(), BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    for r in reports {
        add_counts(r, "perception.failures.missed_by_stage", &mut by_stage);
        add_counts(r, "perception.failures.missed_by_situation", &mut by_situation);
        add_counts(r, "perception.failures.false_by_kind", &mut by_kind);
        add_counts(r, "perception.failures.hypotheses_lost_by_rejection", &mut by_rejection);
        spears += count(r, "spears.total");
        s.harvestable += count(r, "spears.harvestable");
        s.harvested += count(r, "harvest.harvested");
        s.non_target += count(r, "harvest.collateral.non_target");
        s.collateral += count(r, "harvest.collateral.damaged");
        s.in_tray += count(r, "harvest.in_tray");
        s.in_tray_damaged += count(r, "harvest.in_tray_damaged");
        s.throughput += number(r, "harvest.throughput_spears_per_s").unwrap_or(0.0);
        if let (Some(v), Some(t)) = (number(r, "harvest.mean_speed_m_per_s"), number(r, "harvest.over_bed_s")) {
            s.over_bed.0 += v * t;
            s.over_bed.1 += t;
            s.over_bed.2 += 1;
        }
        s.p_harvestable += count(r, "perception.harvestable");
        s.matched += count(r, "perception.matched");
        s.targets += count(r, "perception.targets");
        s.false_tracks += count(r, "perception.false_tracks");
        s.p99 = s.p99.max(number(r, "perception.latency_ms_p99").unwrap_or(0.0));
        let n = count(r, "perception.matched");
        loc.push((number(r, "perception.localisation_rmse_mm"), n));
        height.push((number(r, "perception.height_rmse_mm"), n));
        if let Some(l) = crate::gate::lookup(r, "harvest.losses").and_then(|v| serde_json::from_value::<Losses>(v.clone()).ok()) {
            losses.merge(&l);
        }
    }
    let optima: Vec<(usize, bool)> = reports
        .iter()
        .filter_map(|r| {
            let cuttable = crate::gate::lookup(r, "harvest.optimum.harvestable_cuttable")?.as_u64()?;
            let exact = crate::gate::lookup(r, "harvest.optimum.method")?.as_str()? == "exact";
            Some((usize::try_from(cuttable).ok()?, exact))
        })
        .collect();
    let optimum_cuttable = (!reports.is_empty() && optima.len() == reports.len()).then(|| optima.iter().map(|o| o.0).sum::<usize>());
    let harvest = PooledHarvest {
        harvestable: s.harvestable,
        harvested: s.harvested,
        success_rate: ratio(s.harvested, s.harvestable, 1.0),
        success_ci95: wilson95(s.harvested, s.harvestable),
        non_target: s.non_target,
        collateral_damaged: s.collateral,
        collateral_damage_rate: ratio(s.collateral, s.non_target, 0.0),
        collateral_damage_ci95: wilson95(s.collateral, s.non_target),
        in_tray: s.in_tray,
        in_tray_damaged: s.in_tray_damaged,
        harvested_damage_rate: ratio(s.in_tray_damaged, s.in_tray, 0.0),
        harvested_damage_ci95: wilson95(s.in_tray_damaged, s.in_tray),
        throughput_spears_per_s: if reports.is_empty() { 0.0 } else { s.throughput / reports.len() as f64 },
        mean_speed_m_per_s: (s.over_bed.2 == reports.len() && s.over_bed.1 > 0.0).then(|| s.over_bed.0 / s.over_bed.1),
        spears_per_hour: (s.over_bed.2 == reports.len() && s.over_bed.1 > 0.0).then(|| 3600.0 * s.harvested as f64 / s.over_bed.1),
        losses,
        optimum_cuttable,
        optimum_exact: optimum_cuttable.map(|_| optima.iter().all(|o| o.1)),
        scheduler_efficiency: optimum_cuttable.map(|o| ratio(s.harvested, o, 1.0)),
    };
    let perception = PooledPerception {
        harvestable: s.p_harvestable,
        matched: s.matched,
        targets: s.targets,
        recall: ratio(s.matched, s.p_harvestable, 1.0),
        recall_ci95: wilson95(s.matched, s.p_harvestable),
        precision: if s.targets == 0 { if s.p_harvestable == 0 { 1.0 } else { 0.0 } } else { ratio(s.matched, s.targets, 0.0) },
        precision_ci95: wilson95(s.matched, s.targets),
        localisation_rmse_mm: pooled_rmse(loc),
        height_rmse_mm: pooled_rmse(height),
        false_tracks: s.false_tracks,
        latency_ms_p99: s.p99,
        missed_by_stage: by_stage,
        missed_by_situation: by_situation,
        false_by_kind: by_kind,
        hypotheses_lost_by_rejection: by_rejection,
    };
    let economic_bar_cleared = harvest.success_rate > sim::outcome::BAR_SUCCESS
        && harvest.collateral_damage_rate <= sim::outcome::BAR_COLLATERAL
        && harvest.harvested_damage_rate <= sim::outcome::BAR_HARVESTED_DAMAGE;
    Point { key, params, seeds: reports.len(), runs_failed, spears, harvest, perception, economic_bar_cleared, gates_failed: Vec::new() }
}

/// The pooled points of a sweep's records, each with its first run's index; with
/// `gate_on = "pooled"` each point's `gates_failed` holds the sweep gate's failures on
/// its pooled figures (a point whose every run failed fails with that message).
#[must_use]
pub fn pool_records(plan: &crate::sweep::Plan, records: &[crate::sweep::RunRecord]) -> Vec<(Point, usize)> {
    let rows: Vec<(serde_json::Map<String, Value>, Option<&Value>)> =
        records.iter().map(|r| (r.params.clone(), r.report.as_ref())).collect();
    let mut points = pool(&rows, &plan.varied);
    let mut first = BTreeMap::new();
    for r in records {
        first.entry(point_key(&r.params, &plan.varied)).or_insert(r.run);
    }
    for p in &mut points {
        if plan.gate_on == crate::sweep::GateOn::Pooled && !plan.gate.is_empty() {
            p.gates_failed = if p.seeds == 0 {
                vec!["pooled: every run of the point failed".into()]
            } else {
                let v = serde_json::to_value(&*p).unwrap_or(Value::Null);
                plan.gate.failures(&v).into_iter().map(|m| format!("pooled over {} seeds: sweep {m}", p.seeds)).collect()
            };
        }
    }
    points
        .into_iter()
        .map(|p| {
            let run = first.get(&p.key).copied().unwrap_or(0);
            (p, run)
        })
        .collect()
}

/// `points.csv`: one row per point, the fields of [`Point`] flattened with dotted names
/// (an interval as `…_ci95.lo` and `…_ci95.hi`).
#[must_use]
pub fn csv(points: &[Point], varied: &[String]) -> String {
    let rows: Vec<Vec<(String, String)>> = points
        .iter()
        .map(|p| {
            let mut cols = vec![("key".to_owned(), p.key.clone())];
            for k in varied {
                let v = p.params.get(k).map(|v| match v {
                    Value::String(s) => s.clone(),
                    v => v.to_string(),
                });
                cols.push((format!("params.{k}"), v.unwrap_or_default()));
            }
            let mut v = serde_json::to_value(p).unwrap_or(Value::Null);
            if let Some(o) = v.as_object_mut() {
                o.remove("key");
                o.remove("params");
                o.remove("gates_failed");
            }
            flatten_json("", &v, &mut cols);
            cols.push(("gates_failed".into(), p.gates_failed.len().to_string()));
            cols
        })
        .collect();
    let Some(first) = rows.first() else { return "key\n".into() };
    let field = |s: &str| if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() };
    let mut out = first.iter().map(|c| field(&c.0)).collect::<Vec<_>>().join(",");
    out.push('\n');
    for r in &rows {
        out.push_str(&r.iter().map(|c| field(&c.1)).collect::<Vec<_>>().join(","));
        out.push('\n');
    }
    out
}

fn flatten_json(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    let name = |k: &str| if prefix.is_empty() { k.to_owned() } else { format!("{prefix}.{k}") };
    match v {
        Value::Object(o) => {
            for (k, v) in o {
                flatten_json(&name(k), v, out);
            }
        }
        Value::Array(a) if a.len() == 2 && prefix.ends_with("_ci95") => {
            out.push((format!("{prefix}.lo"), a[0].to_string()));
            out.push((format!("{prefix}.hi"), a[1].to_string()));
        }
        Value::Null => out.push((prefix.to_owned(), String::new())),
        Value::String(s) => out.push((prefix.to_owned(), s.clone())),
        v => out.push((prefix.to_owned(), v.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failure_counts_are_summed_over_a_points_runs() {
        let run = |tracking: u64, decision: u64, unharvestable: u64| {
            serde_json::json!({
                "spears": {"total": 20, "harvestable": 10},
                "perception": {"harvestable": 10, "matched": 10 - tracking - decision, "targets": 10 - tracking - decision + unharvestable,
                    "failures": {
                        "missed_by_stage": {"tracking": tracking, "decision": decision, "blobs": 0},
                        "missed_by_situation": {"cluster": tracking},
                        "false_by_kind": {"unharvestable": unharvestable, "phantom": 0}}}
            })
        };
        let (a, b) = (run(2, 1, 1), run(3, 0, 2));
        let p = pool_point("k".into(), serde_json::Map::new(), 0, &[&a, &b]);
        let q = &p.perception;
        assert_eq!((q.harvestable, q.matched, q.targets), (20, 14, 17));
        assert_eq!(q.missed_by_stage.get("tracking"), Some(&5));
        assert_eq!(q.missed_by_stage.get("decision"), Some(&1));
        assert_eq!(q.missed_by_stage.get("blobs"), Some(&0));
        // The stage counts add up to the pooled misses, the kinds to the false targets.
        assert_eq!(q.missed_by_stage.values().sum::<usize>(), q.harvestable - q.matched);
        assert_eq!(q.false_by_kind.values().sum::<usize>(), q.targets - q.matched);
        assert_eq!(q.missed_by_situation.get("cluster"), Some(&5));
        // An oracle point (no failures block) has none.
        let o = serde_json::json!({"perception": {"harvestable": 10, "matched": 10, "targets": 10}});
        assert!(pool_point("o".into(), serde_json::Map::new(), 0, &[&o]).perception.missed_by_stage.is_empty());
    }

    #[test]
    fn the_optimum_is_pooled_only_when_every_run_searched_it() {
        let run = |harvested: u64, optimum: Option<(u64, &str)>| {
            let mut r = serde_json::json!({"spears": {"total": 20, "harvestable": 10}, "harvest": {"harvested": harvested}});
            if let Some((n, method)) = optimum {
                r["harvest"]["optimum"] = serde_json::json!({"harvestable_cuttable": n, "method": method});
            }
            r
        };
        let (a, b) = (run(7, Some((8, "exact"))), run(5, Some((8, "upper_bound"))));
        let h = pool_point("k".into(), serde_json::Map::new(), 0, &[&a, &b]).harvest;
        assert_eq!((h.optimum_cuttable, h.optimum_exact), (Some(16), Some(false)));
        assert_eq!(h.scheduler_efficiency, Some(12.0 / 16.0));
        let c = run(6, None);
        let h = pool_point("k".into(), serde_json::Map::new(), 0, &[&a, &c]).harvest;
        assert_eq!((h.optimum_cuttable, h.optimum_exact, h.scheduler_efficiency), (None, None, None));
    }

    #[test]
    fn the_mean_speed_pools_bed_length_over_travel_time() {
        // 5 m in 5 s and 5 m in 10 s: 10 m in 15 s, not the mean of 1 and 0.5 m/s.
        let run = |harvested: u64, v: f64, t: f64| serde_json::json!({"harvest": {"harvested": harvested, "mean_speed_m_per_s": v, "over_bed_s": t}});
        let (a, b) = (run(6, 1.0, 5.0), run(9, 0.5, 10.0));
        let h = pool_point("k".into(), serde_json::Map::new(), 0, &[&a, &b]).harvest;
        assert!(h.mean_speed_m_per_s.is_some_and(|v| (v - 10.0 / 15.0).abs() < 1e-12), "{:?}", h.mean_speed_m_per_s);
        assert!(h.spears_per_hour.is_some_and(|r| (r - 15.0 * 3600.0 / 15.0).abs() < 1e-9), "{:?}", h.spears_per_hour);
        let old = serde_json::json!({"harvest": {"harvested": 3}});
        let h = pool_point("k".into(), serde_json::Map::new(), 0, &[&a, &old]).harvest;
        assert_eq!((h.mean_speed_m_per_s, h.spears_per_hour), (None, None));
    }
}
