//! `runs.jsonl` of a sweep: one [`RunRecord`] per finished run (the resume log, a
//! [`JsonlLog`](crate::io::jsonl::JsonlLog)), and running one point into its record.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::closed_loop::Perception;
use crate::gate::{Gate, lookup};
use crate::sweep::file::toml_to_json;
use crate::sweep::plan::Run;

/// One line of `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Index in the expansion.
    pub run: usize,
    /// Stable id.
    pub key: String,
    /// Seed.
    pub seed: u64,
    /// Varied parameters.
    pub params: serde_json::Map<String, serde_json::Value>,
    /// The run's report (`closed_loop::Report` as JSON), `null` when it failed.
    pub report: Option<serde_json::Value>,
    /// Why the run failed, `null` when it did not.
    pub error: Option<String>,
    /// Failed gates (sweep and scenario), one line each; a failed run fails.
    pub gates_failed: Vec<String>,
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
}

/// Reads `runs.jsonl` ([`crate::io::jsonl::read_records`]): a torn last line is
/// dropped, and with `repair` truncated away.
///
/// # Errors
/// An unreadable file, or a malformed line before the last, naming file and line.
pub fn read_records(path: &Path, repair: bool) -> Result<Vec<RunRecord>> {
    crate::io::jsonl::read_records(path, repair)
}

/// A metric of a record, when its report has it as a number.
#[must_use]
pub fn metric(r: &RunRecord, path: &str) -> Option<f64> {
    r.report.as_ref().and_then(|v| lookup(v, path)).and_then(serde_json::Value::as_f64)
}

/// Runs one point and records it; errors and panics become the record's `error`.
pub(crate) fn execute(run: &Run, perception: Perception, sweep_gate: &Gate) -> RunRecord {
    record_run(run, sweep_gate, || {
        let (report, _) = crate::closed_loop::simulate(&run.scenario, perception, false)?;
        serde_json::to_value(&report).context("cannot serialise the report")
    })
}

/// Times `simulate` (the run's report as JSON), catching errors and panics, and checks
/// the sweep's and the run's scenario gates on the report.
fn record_run(run: &Run, sweep_gate: &Gate, simulate: impl FnOnce() -> Result<serde_json::Value>) -> RunRecord {
    let t = Instant::now();
    let (report, error) = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(simulate)) {
        Ok(Ok(v)) => (Some(v), None),
        Ok(Err(e)) => (None, Some(format!("{e:#}"))),
        Err(p) => (None, Some(format!("panicked: {}", crate::panic_message(p.as_ref())))),
    };
    let gates_failed = match (&report, &error) {
        // A run that failed has no figures to gate: its error is reported as such.
        (_, Some(_)) => vec![],
        (Some(v), None) => {
            let mut f: Vec<String> = sweep_gate.failures(v).into_iter().map(|m| format!("sweep {m}")).collect();
            f.extend(run.scenario.gate.failures(v).into_iter().map(|m| format!("scenario {m}")));
            f
        }
        (None, None) => vec!["the run produced no report".into()],
    };
    RunRecord {
        run: run.index,
        key: run.key.clone(),
        seed: run.seed,
        params: run.params.iter().map(|(k, v)| (k.clone(), toml_to_json(v))).collect(),
        report,
        error,
        gates_failed,
        wall_s: t.elapsed().as_secs_f64(),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use anyhow::anyhow;

    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn errors_and_panics_are_recorded_as_failed_runs_and_gates_as_messages() {
        let mut scenario = Scenario::default();
        scenario.gate.success_rate_min = Some(0.9);
        let run = Run { index: 3, key: "k=1,seed=1".into(), seed: 1, params: vec![("k".into(), toml::Value::Integer(1))], scenario };
        let gate = Gate { collateral_damage_rate_max: Some(0.05), ..Gate::default() };
        let r = record_run(&run, &gate, || Err(anyhow!("bed generation failed")));
        assert_eq!((r.run, r.report.is_none()), (3, true));
        assert_eq!(r.error.as_deref(), Some("bed generation failed"));
        assert!(r.gates_failed.is_empty(), "an error is not a gate failure: {:?}", r.gates_failed);
        let r = record_run(&run, &gate, || panic!("boom"));
        assert_eq!(r.error.as_deref(), Some("panicked: boom"));
        assert!(r.gates_failed.is_empty(), "{:?}", r.gates_failed);
        assert_eq!(r.params["k"], 1);
        let report = serde_json::json!({"harvest": {"success_rate": 0.5, "collateral_damage_rate": 0.1}});
        let r = record_run(&run, &gate, || Ok(report.clone()));
        assert_eq!(r.error, None);
        assert_eq!(r.gates_failed.len(), 2, "{:?}", r.gates_failed);
        assert!(r.gates_failed[0].starts_with("sweep gate collateral_damage_rate_max"), "{:?}", r.gates_failed);
        assert!(r.gates_failed[1].starts_with("scenario gate success_rate_min"), "{:?}", r.gates_failed);
    }
}
