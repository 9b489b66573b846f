//! Pass criteria (`[gate]` in a scenario or sweep file): bounds on a run's report, so
//! that a team's CI fails when a change costs harvest. `run` and `sweep` print the gates
//! that failed and exit non-zero.
//!
//! ```toml
//! [gate]
//! success_rate_min = 0.9
//! collateral_damage_rate_max = 0.05
//! recall_min = 0.95
//! ```

use serde::{Deserialize, Serialize};

/// Bounds on report figures; an absent bound is not checked.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gate {
    /// Lowest harvest success rate (`harvest.success_rate`), fraction.
    pub success_rate_min: Option<f64>,
    /// Lowest lower bound of the success rate's 95 % Wilson interval
    /// (`harvest.success_ci95[0]`), fraction: "at least this, with 95 % confidence".
    pub success_rate_ci_lo_min: Option<f64>,
    /// Highest collateral damage rate (`harvest.collateral_damage_rate`), fraction.
    pub collateral_damage_rate_max: Option<f64>,
    /// Highest damage rate of harvested spears (`harvest.harvested_damage_rate`), fraction.
    pub harvested_damage_rate_max: Option<f64>,
    /// Lowest throughput (`harvest.throughput_spears_per_s`), spears/s.
    pub throughput_spears_per_s_min: Option<f64>,
    /// Lowest perception recall (`perception.recall`), fraction.
    pub recall_min: Option<f64>,
    /// Lowest perception precision (`perception.precision`), fraction.
    pub precision_min: Option<f64>,
    /// Highest localisation RMSE (`perception.localisation_rmse_mm`), mm.
    pub localisation_rmse_mm_max: Option<f64>,
    /// Highest height RMSE (`perception.height_rmse_mm`), mm.
    pub height_rmse_mm_max: Option<f64>,
    /// Highest 99th-percentile pipeline latency (`perception.latency_ms_p99`), ms.
    pub latency_ms_p99_max: Option<f64>,
    /// Whether the thesis's economic bar must be cleared (`economic_bar_cleared`).
    pub economic_bar: Option<bool>,
}

impl Gate {
    /// Whether any bound is set.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// The bounds as (gate key, report path, bound, is_min, whether the figure is a
    /// fraction).
    fn bounds(&self) -> [(&'static str, &'static str, Option<f64>, bool, bool); 10] {
        [
            ("success_rate_min", "harvest.success_rate", self.success_rate_min, true, true),
            ("success_rate_ci_lo_min", "harvest.success_ci95.0", self.success_rate_ci_lo_min, true, true),
            ("collateral_damage_rate_max", "harvest.collateral_damage_rate", self.collateral_damage_rate_max, false, true),
            ("harvested_damage_rate_max", "harvest.harvested_damage_rate", self.harvested_damage_rate_max, false, true),
            ("throughput_spears_per_s_min", "harvest.throughput_spears_per_s", self.throughput_spears_per_s_min, true, false),
            ("recall_min", "perception.recall", self.recall_min, true, true),
            ("precision_min", "perception.precision", self.precision_min, true, true),
            ("localisation_rmse_mm_max", "perception.localisation_rmse_mm", self.localisation_rmse_mm_max, false, false),
            ("height_rmse_mm_max", "perception.height_rmse_mm", self.height_rmse_mm_max, false, false),
            ("latency_ms_p99_max", "perception.latency_ms_p99", self.latency_ms_p99_max, false, false),
        ]
    }

    /// Checks the bounds before anything runs: each finite, the fractions' bounds in
    /// [0, 1], the others at least 0.
    ///
    /// # Errors
    /// A message naming the first invalid key.
    pub fn validate(&self) -> Result<(), String> {
        for (key, _, bound, _, fraction) in self.bounds() {
            let Some(b) = bound else { continue };
            if !(b.is_finite() && b >= 0.0 && (!fraction || b <= 1.0)) {
                let range = if fraction { "a fraction in [0, 1]" } else { "finite and >= 0" };
                return Err(format!("invalid value for `gate.{key}`: {b} (must be {range})"));
            }
        }
        Ok(())
    }

    /// The failed gates of a report (its JSON form), each as one line naming the gate,
    /// the value and the bound. A figure missing from the report fails its gate.
    #[must_use]
    pub fn failures(&self, report: &serde_json::Value) -> Vec<String> {
        let mut out = Vec::new();
        for (key, path, bound, is_min, _) in self.bounds() {
            let Some(bound) = bound else { continue };
            match lookup(report, path).and_then(serde_json::Value::as_f64) {
                Some(v) if (is_min && v >= bound) || (!is_min && v <= bound) => {}
                Some(v) => out.push(format!("gate {key} = {bound}: {path} is {v:.4}")),
                None => out.push(format!("gate {key} = {bound}: the report has no {path}")),
            }
        }
        if let Some(want) = self.economic_bar {
            let got = report.get("economic_bar_cleared").and_then(serde_json::Value::as_bool);
            if got != Some(want) {
                out.push(format!(
                    "gate economic_bar = {want}: economic_bar_cleared is {}",
                    got.map_or("missing".into(), |b| b.to_string())
                ));
            }
        }
        out
    }
}

/// The value at a dotted path (`harvest.success_rate`) of a JSON object; a numeric
/// segment indexes an array (`harvest.success_ci95.0`).
#[must_use]
pub fn lookup<'a>(v: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.').try_fold(v, |v, k| match v {
        serde_json::Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get(i)),
        _ => v.get(k),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_pass_fail_and_missing_figures() {
        let report = serde_json::json!({"harvest": {"success_rate": 0.8, "collateral_damage_rate": 0.01}, "economic_bar_cleared": false});
        let gate = Gate { success_rate_min: Some(0.9), collateral_damage_rate_max: Some(0.05), recall_min: Some(0.5), ..Gate::default() };
        let f = gate.failures(&report);
        assert_eq!(f.len(), 2, "{f:?}");
        assert!(f[0].contains("success_rate_min") && f[0].contains("0.8000"), "{f:?}");
        assert!(f[1].contains("perception.recall"), "{f:?}");
        let ok = Gate { success_rate_min: Some(0.8), economic_bar: Some(false), ..Gate::default() };
        assert!(ok.failures(&report).is_empty());
        assert!(Gate::default().is_empty() && !ok.is_empty());
    }

    #[test]
    fn the_interval_bound_reads_the_lower_end_of_the_success_interval() {
        let report = serde_json::json!({"harvest": {"success_rate": 0.9, "success_ci95": [0.62, 0.98]}});
        let strict = Gate { success_rate_ci_lo_min: Some(0.7), ..Gate::default() };
        let f = strict.failures(&report);
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(f[0].contains("success_rate_ci_lo_min") && f[0].contains("0.6200"), "{f:?}");
        assert!(Gate { success_rate_ci_lo_min: Some(0.6), ..Gate::default() }.failures(&report).is_empty());
        assert!(lookup(&report, "harvest.success_ci95.2").is_none());
    }
}
