//! `harvest-twin sweep SWEEP.toml --out DIR` and `harvest-twin sweep-merge OUT DIR...`:
//! a scenario run for every point of a parameter grid (and every seed), with a summary
//! table, plots, Pareto fronts, an HTML report and pass criteria for CI.
//!
//! A sweep file (TOML, strict) names a base scenario and the parameters to vary by
//! their dotted scenario keys:
//!
//! ```toml
//! name = "speed"
//! base = "../scenarios/default.toml"   # relative to the sweep file
//! perception = "oracle"                # or "pipeline" (the default)
//! seeds = [1, 2]                       # default: the base scenario's run.seed
//! seed = 7                             # seeds the random samples of `samples` axes
//! [set]                                # fixed overrides applied to every run
//! "bed.length_m" = 3.0
//! [[vary]]
//! key = "tractor.speed_m_per_s"
//! values = [0.5, 1.0]                  # or range = [0.5, 2.5] with step = 0.5 or samples = 8
//! [gate]                               # scenarios::gate::Gate, checked on every run
//! success_rate_min = 0.8
//! ```
//!
//! The runs are the cartesian product of the `[[vary]]` axes (the first axis varies
//! slowest), each with every seed; a run's index in that expansion is its `run`, and
//! `--shard K/N` runs the runs with `run % N == K`. Every point is parsed against the
//! scenario schema before anything runs, so a misspelt key or a value out of range is
//! reported naming the sweep file and the key. A float without a fraction given to a
//! key the schema wants as an integer (`pipeline.tracking.min_track_length = 3.0`, or
//! any value of a `range` axis) is retried as that integer.
//!
//! Outputs in DIR: `sweep.json` (the expanded plan; a re-run into DIR with another
//! sweep is refused), `runs.jsonl` (one line per finished run, appended atomically: the
//! resume log — a re-run skips the runs it lists, so a crash loses only the runs in
//! flight), and the summary, plots and report of [`crate::sweep_report`], all written
//! from `runs.jsonl`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::gate::Gate;
use crate::io::jsonl::JsonlLog;
use crate::run_cmd::Perception;
use crate::scenario::{Scenario, ScenarioError};

/// Most runs a sweep may expand to.
pub const MAX_RUNS: usize = 1_000_000;

/// Tolerance of a `range` with a `step`: the end is included when it is within this of
/// a step, in units of the step.
pub const RANGE_END_TOLERANCE: f64 = 1e-9;

/// A sweep file, as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Short name used in reports.
    #[serde(default)]
    pub name: String,
    /// What the sweep is for.
    #[serde(default)]
    pub description: String,
    /// The base scenario, relative to the sweep file.
    pub base: PathBuf,
    /// Where the robot's targets come from (`run_cmd::Perception`, case-insensitive).
    #[serde(default = "default_perception")]
    pub perception: String,
    /// Seeds every point is run with (default: the base scenario's `run.seed`).
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
    /// Seed of the random samples of `samples` axes.
    #[serde(default = "default_sweep_seed")]
    pub seed: u64,
    /// Fixed overrides by dotted key (nested tables are flattened to dotted keys).
    #[serde(default)]
    pub set: toml::Table,
    /// The varied parameters, one axis each.
    #[serde(default)]
    pub vary: Vec<Vary>,
    /// Pass criteria checked on every run.
    #[serde(default)]
    pub gate: Gate,
}

fn default_perception() -> String {
    "pipeline".into()
}

fn default_sweep_seed() -> u64 {
    1
}

/// One varied parameter (`[[vary]]`): a list of `values`, or a `range` with a `step`
/// (end included within [`RANGE_END_TOLERANCE`] steps) or a number of uniform random
/// `samples` in `[range[0], range[1])`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vary {
    /// Dotted scenario key, e.g. `tractor.speed_m_per_s`.
    pub key: String,
    /// Grid values (floats, integers, booleans, strings or arrays).
    #[serde(default)]
    pub values: Option<Vec<toml::Value>>,
    /// Closed range `[start, end]` for `step` or `samples`.
    #[serde(default)]
    pub range: Option<[f64; 2]>,
    /// Step of the range.
    #[serde(default)]
    pub step: Option<f64>,
    /// Number of uniform random samples in the range.
    #[serde(default)]
    pub samples: Option<usize>,
}

impl Vary {
    /// The axis's values; `axis` (its index in the file) selects the random stream of a
    /// `samples` axis, so that axes draw independently of each other.
    ///
    /// # Errors
    /// A message saying which combination of `values`/`range`/`step`/`samples` is wrong.
    pub fn values(&self, sweep_seed: u64, axis: usize) -> Result<Vec<toml::Value>, String> {
        match (&self.values, self.range, self.step, self.samples) {
            (Some(v), None, None, None) => {
                if v.is_empty() {
                    return Err("`values` is empty".into());
                }
                Ok(v.clone())
            }
            (None, Some([a, b]), Some(step), None) => {
                if !(a.is_finite() && b.is_finite() && a <= b) {
                    return Err(format!("`range` = [{a}, {b}] must be finite with start <= end"));
                }
                if !(step > 0.0 && step.is_finite()) {
                    return Err(format!("`step` = {step} must be > 0"));
                }
                let n = ((b - a) / step + RANGE_END_TOLERANCE).floor() as usize + 1;
                if n > MAX_RUNS {
                    return Err(format!("`range` with `step` = {step} gives {n} values (at most {MAX_RUNS})"));
                }
                Ok((0..n).map(|i| toml::Value::Float(a + i as f64 * step)).collect())
            }
            (None, Some([a, b]), None, Some(n)) => {
                if !(a.is_finite() && b.is_finite() && a < b) {
                    return Err(format!("`range` = [{a}, {b}] must be finite with start < end"));
                }
                if n == 0 || n > MAX_RUNS {
                    return Err(format!("`samples` = {n} must be in 1..={MAX_RUNS}"));
                }
                let mut rng = ChaCha8Rng::seed_from_u64(sweep_seed);
                rng.set_stream(axis as u64);
                Ok((0..n).map(|_| toml::Value::Float(rng.random_range(a..b))).collect())
            }
            _ => Err("give either `values`, or `range` with one of `step` and `samples`".into()),
        }
    }
}

/// One run of a sweep: a point of the grid with one seed, parsed into its scenario.
#[derive(Debug, Clone)]
pub struct Run {
    /// Index in the full expansion.
    pub index: usize,
    /// Stable id from the point's values and the seed.
    pub key: String,
    /// Seed (`run.seed`).
    pub seed: u64,
    /// The varied keys and their values, in `[[vary]]` order.
    pub params: Vec<(String, toml::Value)>,
    /// The scenario the run simulates.
    pub scenario: Scenario,
}

/// A loaded, expanded and validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file.
    pub path: PathBuf,
    /// Its contents.
    pub file: SweepFile,
    /// The base scenario file.
    pub base_path: PathBuf,
    /// The varied keys, in `[[vary]]` order.
    pub varied: Vec<String>,
    /// The fixed overrides, flattened.
    pub set: Vec<(String, toml::Value)>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Every run, in expansion order.
    pub runs: Vec<Run>,
}

/// Sets a dotted key in a TOML table, creating intermediate tables.
///
/// # Errors
/// An empty key segment, or an intermediate key that holds a value, not a table.
pub fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{key}` is not a dotted key"));
    }
    let (last, path) = parts.split_last().ok_or_else(|| format!("`{key}` is empty"))?;
    let mut t = table;
    for (i, p) in path.iter().enumerate() {
        let entry = t.entry((*p).to_owned()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(inner) => inner,
            _ => return Err(format!("`{}` is a value, not a table", parts[..=i].join("."))),
        };
    }
    t.insert((*last).to_owned(), value);
    Ok(())
}

/// Flattens nested tables to dotted leaf keys (`{bed = {length_m = 2}}` -> `bed.length_m`).
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in table {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(t) => flatten(&key, t, out),
            v => out.push((key, v.clone())),
        }
    }
}

/// A value as it appears in run keys and tables: compact JSON (`1.5`, `"cover_off"`, `[0,1]`).
#[must_use]
pub fn value_text(v: &toml::Value) -> String {
    serde_json::to_string(&toml_to_json(v)).unwrap_or_else(|_| v.to_string())
}

/// A TOML value as JSON (datetimes become strings).
#[must_use]
pub fn toml_to_json(v: &toml::Value) -> serde_json::Value {
    use serde_json::Value as J;
    match v {
        toml::Value::String(s) => J::String(s.clone()),
        toml::Value::Integer(i) => J::from(*i),
        toml::Value::Float(f) => serde_json::Number::from_f64(*f).map_or(J::Null, J::Number),
        toml::Value::Boolean(b) => J::Bool(*b),
        toml::Value::Datetime(d) => J::String(d.to_string()),
        toml::Value::Array(a) => J::Array(a.iter().map(toml_to_json).collect()),
        toml::Value::Table(t) => J::Object(t.iter().map(|(k, v)| (k.clone(), toml_to_json(v))).collect()),
    }
}

/// The stable id of a run: `key=value` of every varied parameter, then the seed.
#[must_use]
pub fn run_key(params: &[(String, toml::Value)], seed: u64) -> String {
    let mut parts: Vec<String> = params.iter().map(|(k, v)| format!("{k}={}", value_text(v))).collect();
    parts.push(format!("seed={seed}"));
    parts.join(",")
}

/// Applies the assignments to the base scenario table and parses the result with the
/// strict schema. A float without a fraction that the schema rejects at its own key
/// (an integer field) is retried as an integer.
fn apply(base: &toml::Table, base_path: &Path, assignments: &[(String, toml::Value)]) -> Result<Scenario, String> {
    let mut values: Vec<(String, toml::Value)> = assignments.to_vec();
    loop {
        let mut table = base.clone();
        for (k, v) in &values {
            set_dotted(&mut table, k, v.clone())?;
        }
        let text = toml::to_string(&table).map_err(|e| format!("cannot write the scenario as TOML: {e}"))?;
        match Scenario::from_toml(&text, base_path) {
            Ok(mut s) => {
                if s.name == Scenario::default().name || s.name.is_empty() {
                    s.name = base_path.file_stem().map_or_else(|| "scenario".into(), |n| n.to_string_lossy().into_owned());
                }
                return Ok(s);
            }
            Err(ScenarioError::Key { key, message, .. }) => {
                // An integral float at exactly the rejected key: the schema wants an integer.
                let integral =
                    values.iter().position(|(k, v)| *k == key && v.as_float().is_some_and(|f| f.fract() == 0.0 && f.abs() < 9.0e15));
                match integral.and_then(|i| values[i].1.as_float().map(|f| (i, f))) {
                    Some((i, f)) => values[i].1 = toml::Value::Integer(f as i64),
                    None => return Err(format!("key `{key}`: {message}")),
                }
            }
            Err(e) => return Err(e.to_string()),
        }
    }
}

impl Sweep {
    /// Loads a sweep file, expands it and parses every run's scenario.
    ///
    /// # Errors
    /// Naming the sweep file and the key: syntax, unknown keys, a base scenario that
    /// cannot be read, a dotted key or value the scenario schema rejects, duplicate
    /// runs, or too many runs.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read sweep file {}", path.display()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let file: SweepFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            anyhow!("{}: key `{key}`: {}", path.display(), e.into_inner().message())
        })?;
        let p = path.display();
        let base_path = path.parent().unwrap_or(Path::new("")).join(&file.base);
        let base_text = std::fs::read_to_string(&base_path)
            .with_context(|| format!("{p}: key `base`: cannot read the base scenario {}", base_path.display()))?;
        let base: toml::Table = toml::from_str(&base_text).map_err(|e| anyhow!("{p}: base scenario {}: {e}", base_path.display()))?;
        let mut set = Vec::new();
        flatten("", &file.set, &mut set);
        let reserved = |k: &str| k == "run.seed" || k == "run" || k == "name";
        for (k, v) in &set {
            if reserved(k) {
                bail!("{p}: [set] key `{k}`: set seeds with the sweep's `seeds` key, the name with its `name`");
            }
            apply(&base, &base_path, &[(k.clone(), v.clone())]).map_err(|e| anyhow!("{p}: [set] key `{k}` = {}: {e}", value_text(v)))?;
        }
        let with_set = apply(&base, &base_path, &set).map_err(|e| anyhow!("{p}: [set]: {e}"))?;
        let mut axes: Vec<Vec<toml::Value>> = Vec::new();
        let mut varied: Vec<String> = Vec::new();
        for (i, vary) in file.vary.iter().enumerate() {
            let k = &vary.key;
            if reserved(k) {
                bail!("{p}: [[vary]] key `{k}`: vary seeds with the sweep's `seeds` key");
            }
            if varied.contains(k) {
                bail!("{p}: [[vary]] key `{k}` is varied twice");
            }
            if set.iter().any(|(s, _)| s == k) {
                bail!("{p}: [[vary]] key `{k}` is also in [set]");
            }
            let values = vary.values(file.seed, i).map_err(|e| anyhow!("{p}: [[vary]] key `{k}`: {e}"))?;
            for v in &values {
                let mut a = set.clone();
                a.push((k.clone(), v.clone()));
                apply(&base, &base_path, &a).map_err(|e| anyhow!("{p}: [[vary]] key `{k}` = {}: {e}", value_text(v)))?;
            }
            axes.push(values);
            varied.push(k.clone());
        }
        let seeds = file.seeds.clone().unwrap_or_else(|| vec![with_set.run.seed]);
        if seeds.is_empty() {
            bail!("{p}: key `seeds`: the list is empty");
        }
        let points = axes.iter().try_fold(1usize, |n, a| n.checked_mul(a.len())).unwrap_or(usize::MAX);
        if points.saturating_mul(seeds.len()) > MAX_RUNS {
            bail!("{p}: the sweep expands to more than {MAX_RUNS} runs");
        }
        let mut runs = Vec::with_capacity(points * seeds.len());
        let mut keys = BTreeSet::new();
        for point in 0..points {
            // Odometer decoding: the last axis varies fastest.
            let mut rest = point;
            let mut idx = vec![0; axes.len()];
            for (a, axis) in axes.iter().enumerate().rev() {
                idx[a] = rest % axis.len();
                rest /= axis.len();
            }
            let params: Vec<(String, toml::Value)> =
                varied.iter().zip(&axes).zip(&idx).map(|((k, ax), &i)| (k.clone(), ax[i].clone())).collect();
            let mut a = set.clone();
            a.extend(params.iter().cloned());
            let scenario = apply(&base, &base_path, &a).map_err(|e| anyhow!("{p}: point {}: {e}", run_key(&params, seeds[0])))?;
            for &seed in &seeds {
                let key = run_key(&params, seed);
                if !keys.insert(key.clone()) {
                    bail!("{p}: run `{key}` appears twice (repeated values or seeds)");
                }
                let mut sc = scenario.clone();
                sc.run.seed = seed;
                runs.push(Run { index: runs.len(), key, seed, params: params.clone(), scenario: sc });
            }
        }
        Ok(Self { path: path.to_owned(), file, base_path, varied, set, seeds, runs })
    }

    /// The sweep's perception source.
    ///
    /// # Errors
    /// A name that is no perception source of this build, naming the file and the key.
    pub fn perception(&self) -> Result<Perception> {
        <Perception as clap::ValueEnum>::from_str(&self.file.perception, true).map_err(|_| {
            let names: Vec<String> = <Perception as clap::ValueEnum>::value_variants()
                .iter()
                .filter_map(|v| clap::ValueEnum::to_possible_value(v).map(|p| p.get_name().to_owned()))
                .collect();
            anyhow!(
                "{}: key `perception`: `{}` is not a perception source of this build (one of: {})",
                self.path.display(),
                self.file.perception,
                names.join(", ")
            )
        })
    }

    /// The plan written to `sweep.json`.
    #[must_use]
    pub fn plan(&self) -> Plan {
        Plan {
            sweep: self.path.display().to_string(),
            name: if self.file.name.is_empty() {
                self.path.file_stem().map_or_else(|| "sweep".into(), |s| s.to_string_lossy().into_owned())
            } else {
                self.file.name.clone()
            },
            description: self.file.description.clone(),
            base: self.base_path.display().to_string(),
            perception: self.file.perception.to_lowercase(),
            seeds: self.seeds.clone(),
            varied: self.varied.clone(),
            set: self.set.iter().map(|(k, v)| (k.clone(), toml_to_json(v))).collect(),
            gate: self.file.gate,
            runs: self
                .runs
                .iter()
                .map(|r| PlannedRun {
                    run: r.index,
                    key: r.key.clone(),
                    seed: r.seed,
                    params: r.params.iter().map(|(k, v)| (k.clone(), toml_to_json(v))).collect(),
                    bed_length_m: f64::from(r.scenario.bed.length_m),
                    scenario_fnv1a64: scenario_hash(&r.scenario),
                })
                .collect(),
        }
    }
}

/// FNV-1a (64 bit) of the scenario's JSON form, as hex: identifies what a run simulates.
fn scenario_hash(s: &Scenario) -> String {
    let text = serde_json::to_string(s).unwrap_or_default();
    let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
    format!("{h:016x}")
}

/// `sweep.json`: the expanded plan of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The sweep file, as given.
    pub sweep: String,
    /// Sweep name.
    pub name: String,
    /// Sweep description.
    pub description: String,
    /// The base scenario file.
    pub base: String,
    /// Perception source.
    pub perception: String,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Varied keys, in `[[vary]]` order.
    pub varied: Vec<String>,
    /// Fixed overrides.
    pub set: serde_json::Map<String, serde_json::Value>,
    /// The sweep's gate.
    pub gate: Gate,
    /// Every run of the expansion.
    pub runs: Vec<PlannedRun>,
}

/// One run of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedRun {
    /// Index in the expansion.
    pub run: usize,
    /// Stable id.
    pub key: String,
    /// Seed.
    pub seed: u64,
    /// Varied parameters.
    pub params: serde_json::Map<String, serde_json::Value>,
    /// Bed length, m.
    pub bed_length_m: f64,
    /// Hash of the full scenario of the run.
    pub scenario_fnv1a64: String,
}

impl Plan {
    /// Whether two plans describe the same runs (file paths and descriptions may differ).
    #[must_use]
    pub fn same_sweep(&self, other: &Self) -> bool {
        self.name == other.name
            && self.perception == other.perception
            && self.seeds == other.seeds
            && self.varied == other.varied
            && self.gate == other.gate
            && self.runs == other.runs
    }

    /// Loads `DIR/sweep.json`.
    ///
    /// # Errors
    /// A missing or malformed file, named.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))
    }
}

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
    /// The run's report (`run_cmd::Report` as JSON), `null` when it failed.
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

/// Options of [`run_sweep`].
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The sweep file.
    pub sweep: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Runs in parallel (at least 1).
    pub jobs: usize,
    /// This shard (k, n): runs with `run % n == k`.
    pub shard: (usize, usize),
    /// Run at most this many of the runs still to do, then write the outputs.
    pub max_runs: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
}

/// A failed gate of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GateFailure {
    /// Run index.
    pub run: usize,
    /// Run key (the parameters and the seed).
    pub key: String,
    /// What failed.
    pub message: String,
}

/// What [`run_sweep`] did.
#[derive(Debug, Clone, Serialize)]
pub struct SweepSummary {
    /// Runs of this shard in the plan.
    pub planned: usize,
    /// Runs done by this invocation (failed ones included).
    pub done: usize,
    /// Runs found finished in `runs.jsonl` and skipped.
    pub skipped: usize,
    /// Runs of this invocation that failed (error or panic).
    pub failed: usize,
    /// Simulated bed length of the runs done without error, m.
    pub bed_m: f64,
    /// Wall time of the runs, s.
    pub wall_s: f64,
    /// Sweep throughput: simulated bed metres per wall-clock minute.
    pub bed_m_per_wall_min: f64,
    /// Failed gates of every recorded run, in run order.
    pub gate_failures: Vec<GateFailure>,
    /// `DIR/report.html`.
    pub report: PathBuf,
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| (*s).to_owned()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_else(|| "panic".into())
}

/// Runs one point and records it; errors and panics become the record's `error`.
fn execute(run: &Run, perception: Perception, sweep_gate: &Gate) -> RunRecord {
    record_run(run, sweep_gate, || {
        let (report, _) = crate::run_cmd::simulate(&run.scenario, perception, false)?;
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
        Err(p) => (None, Some(format!("panicked: {}", panic_message(p.as_ref())))),
    };
    let gates_failed = match (&report, &error) {
        (_, Some(e)) => vec![format!("the run failed: {e}")],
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

/// Writes `DIR/sweep.json`, or checks that the one there is the same sweep.
fn check_or_write_plan(out: &Path, plan: &Plan) -> Result<()> {
    let path = out.join("sweep.json");
    if path.exists() {
        let old = Plan::load(&path)?;
        if !old.same_sweep(plan) {
            bail!(
                "{} holds another sweep (`{}` from {}, {} runs) than `{}` from {} ({} runs); use another --out",
                path.display(),
                old.name,
                old.sweep,
                old.runs.len(),
                plan.name,
                plan.sweep,
                plan.runs.len()
            );
        }
    }
    write_atomic(&path, (serde_json::to_string_pretty(plan)? + "\n").as_bytes())
}

/// Writes a file through a temporary file and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}

/// Failed gates of the records, in run order.
fn gate_failures(records: &[RunRecord]) -> Vec<GateFailure> {
    records.iter().flat_map(|r| r.gates_failed.iter().map(|m| GateFailure { run: r.run, key: r.key.clone(), message: m.clone() })).collect()
}

/// The records sorted by run index with duplicate keys dropped (the first kept), each
/// checked against the plan.
fn ordered(plan: &Plan, records: Vec<RunRecord>, source: &Path) -> Result<Vec<RunRecord>> {
    let by_key: BTreeMap<&str, usize> = plan.runs.iter().map(|r| (r.key.as_str(), r.run)).collect();
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for r in records {
        match by_key.get(r.key.as_str()) {
            Some(&i) if i == r.run => {}
            _ => bail!("{}: run {} `{}` is not in the sweep's plan", source.display(), r.run, r.key),
        }
        if seen.insert(r.key.clone()) {
            out.push(r);
        }
    }
    out.sort_by_key(|r| r.run);
    Ok(out)
}

/// Runs (or resumes) a sweep and writes its outputs.
///
/// # Errors
/// An invalid sweep (before anything runs), a folder holding another sweep, or a file
/// that cannot be written. Failed runs and gates are not errors: they are recorded and
/// returned in the summary.
pub fn run_sweep(opts: &SweepOptions) -> Result<SweepSummary> {
    let sweep = Sweep::load(&opts.sweep)?;
    let perception = sweep.perception()?;
    let (k, n) = opts.shard;
    if n == 0 || k >= n {
        bail!("invalid shard {k}/{n}: K must be in 0..N");
    }
    let out = &opts.out;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let plan = sweep.plan();
    check_or_write_plan(out, &plan)?;
    let runs_path = out.join("runs.jsonl");
    let (log, existing) = JsonlLog::<RunRecord>::open(&runs_path)?;
    let existing = ordered(&plan, existing, &runs_path)?;
    let done: BTreeSet<&str> = existing.iter().map(|r| r.key.as_str()).collect();
    let mine: Vec<&Run> = sweep.runs.iter().filter(|r| r.index % n == k).collect();
    let mut todo: Vec<&Run> = mine.iter().copied().filter(|r| !done.contains(r.key.as_str())).collect();
    let skipped = mine.len() - todo.len();
    if let Some(m) = opts.max_runs {
        todo.truncate(m);
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(opts.jobs.max(1)).build().context("cannot start the worker threads")?;
    let bar = crate::progress::bar(opts.progress, todo.len() as u64, "sweep");
    let wall = Instant::now();
    let finished: Vec<(bool, f64)> = pool.install(|| {
        use rayon::prelude::*;
        todo.par_iter()
            .map(|run| {
                let rec = execute(run, perception, &sweep.file.gate);
                log.append(&rec)?;
                bar.inc(1);
                Ok((rec.error.is_none(), f64::from(run.scenario.bed.length_m)))
            })
            .collect::<Result<Vec<_>>>()
    })?;
    let wall_s = wall.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let records = ordered(&plan, read_records(&runs_path, false)?, &runs_path)?;
    let report = crate::sweep_report::write(out, &plan, &records)?;
    let bed_m = finished.iter().filter(|f| f.0).fold(0.0, |sum, f| sum + f.1);
    Ok(SweepSummary {
        planned: mine.len(),
        done: finished.len(),
        skipped,
        failed: finished.iter().filter(|f| !f.0).count(),
        bed_m,
        wall_s,
        bed_m_per_wall_min: if wall_s > 0.0 { bed_m / (wall_s / 60.0) } else { 0.0 },
        gate_failures: gate_failures(&records),
        report,
    })
}

/// What [`merge`] did.
#[derive(Debug, Clone, Serialize)]
pub struct MergeSummary {
    /// Runs in the plan.
    pub planned: usize,
    /// Runs recorded in the merged `runs.jsonl`.
    pub recorded: usize,
    /// Duplicate records dropped.
    pub duplicates: usize,
    /// Recorded runs that failed.
    pub failed: usize,
    /// Failed gates, in run order.
    pub gate_failures: Vec<GateFailure>,
    /// `OUT/report.html`.
    pub report: PathBuf,
}

/// Joins the outputs of sweep shards (each `DIR/sweep.json` and `DIR/runs.jsonl`) into
/// `OUT/runs.jsonl` sorted by run index, duplicates by key dropped, and writes the
/// summary and report of the whole.
///
/// # Errors
/// No input, inputs with different plans, a malformed record, or a failed write.
pub fn merge(out: &Path, dirs: &[PathBuf]) -> Result<MergeSummary> {
    let Some(first) = dirs.first() else { bail!("sweep-merge: no shard folders given") };
    let plan = Plan::load(&first.join("sweep.json"))?;
    let mut all = Vec::new();
    for d in dirs {
        let p = Plan::load(&d.join("sweep.json"))?;
        if !p.same_sweep(&plan) {
            bail!(
                "{} is another sweep (`{}`) than {} (`{}`)",
                d.join("sweep.json").display(),
                p.name,
                first.join("sweep.json").display(),
                plan.name
            );
        }
        let path = d.join("runs.jsonl");
        let recs = read_records(&path, false)?;
        all.extend(ordered(&plan, recs, &path)?);
    }
    let total = all.len();
    let records = ordered(&plan, all, out)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    check_or_write_plan(out, &plan)?;
    let mut text = String::new();
    for r in &records {
        text.push_str(&serde_json::to_string(r)?);
        text.push('\n');
    }
    write_atomic(&out.join("runs.jsonl"), text.as_bytes())?;
    let report = crate::sweep_report::write(out, &plan, &records)?;
    Ok(MergeSummary {
        planned: plan.runs.len(),
        recorded: records.len(),
        duplicates: total - records.len(),
        failed: records.iter().filter(|r| r.error.is_some()).count(),
        gate_failures: gate_failures(&records),
        report,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn dotted_keys_create_tables_and_refuse_values_as_tables() {
        let mut t = toml::Table::new();
        set_dotted(&mut t, "a.b.c", toml::Value::Integer(3)).unwrap();
        assert_eq!(t["a"]["b"]["c"].as_integer(), Some(3));
        assert!(set_dotted(&mut t, "a.b.c.d", toml::Value::Integer(1)).unwrap_err().contains("`a.b.c`"));
        assert!(set_dotted(&mut t, "a..b", toml::Value::Integer(1)).is_err());
    }

    #[test]
    fn errors_and_panics_are_recorded_as_failed_runs_and_gates_as_messages() {
        let mut scenario = Scenario::default();
        scenario.gate.success_rate_min = Some(0.9);
        let run = Run { index: 3, key: "k=1,seed=1".into(), seed: 1, params: vec![("k".into(), toml::Value::Integer(1))], scenario };
        let gate = Gate { collateral_damage_rate_max: Some(0.05), ..Gate::default() };
        let r = record_run(&run, &gate, || Err(anyhow!("bed generation failed")));
        assert_eq!((r.run, r.report.is_none()), (3, true));
        assert_eq!(r.error.as_deref(), Some("bed generation failed"));
        assert_eq!(r.gates_failed, ["the run failed: bed generation failed"]);
        let r = record_run(&run, &gate, || panic!("boom"));
        assert_eq!(r.error.as_deref(), Some("panicked: boom"));
        assert_eq!(r.params["k"], 1);
        let report = serde_json::json!({"harvest": {"success_rate": 0.5, "collateral_damage_rate": 0.1}});
        let r = record_run(&run, &gate, || Ok(report.clone()));
        assert_eq!(r.error, None);
        assert_eq!(r.gates_failed.len(), 2, "{:?}", r.gates_failed);
        assert!(r.gates_failed[0].starts_with("sweep gate collateral_damage_rate_max"), "{:?}", r.gates_failed);
        assert!(r.gates_failed[1].starts_with("scenario gate success_rate_min"), "{:?}", r.gates_failed);
    }
}
