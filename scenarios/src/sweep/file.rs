//! A sweep file as written (TOML, strict): the base scenario, the `[set]` overrides and
//! the `[[vary]]` axes by dotted scenario key, and the dotted-key edits that apply a
//! point's values to the base scenario's table before it is parsed with the schema.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::gate::Gate;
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
    /// Where the robot's targets come from (`closed_loop::Perception`, case-insensitive).
    #[serde(default = "default_perception")]
    pub perception: String,
    /// Seeds every point is run with: a list, or `{ count = N, first = S }` for S, S+1,
    /// ..., S+N-1 (default: the base scenario's `run.seed`).
    #[serde(default)]
    pub seeds: Option<Seeds>,
    /// Seed of the random samples of `samples` axes.
    #[serde(default = "default_sweep_seed")]
    pub seed: u64,
    /// Fixed overrides by dotted key (nested tables are flattened to dotted keys).
    #[serde(default)]
    pub set: toml::Table,
    /// The varied parameters, one axis each.
    #[serde(default)]
    pub vary: Vec<Vary>,
    /// Pass criteria.
    #[serde(default)]
    pub gate: Gate,
    /// What the `[gate]` is checked on: the pooled figures of each parameter point over
    /// its seeds (`"pooled"`, the default) or every run on its own (`"run"`).
    #[serde(default)]
    pub gate_on: GateOn,
    /// The subset `--quick` runs instead (fewer seeds, fewer values of some axes).
    #[serde(default)]
    pub quick: Option<Quick>,
}

/// `[quick]`: what `harvest-twin sweep --quick` runs instead of the whole sweep.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quick {
    /// Seeds instead of the sweep's.
    #[serde(default)]
    pub seeds: Option<Seeds>,
    /// Per varied key, the values to keep instead of the axis's.
    #[serde(default)]
    pub values: BTreeMap<String, Vec<toml::Value>>,
}

/// The varied key that selects the base scenario file of a point (its values are paths
/// relative to the sweep file): a sweep over several scenarios.
pub const SCENARIO_KEY: &str = "scenario";

/// The seeds of a sweep file.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    /// An explicit list.
    List(Vec<u64>),
    /// `count` consecutive seeds from `first`.
    Range {
        /// How many seeds.
        count: usize,
        /// The first seed.
        first: u64,
    },
}

impl Seeds {
    /// The seeds, in order.
    ///
    /// # Errors
    /// An empty list or count, or a range past the largest seed.
    pub fn list(&self) -> Result<Vec<u64>, String> {
        match self {
            Self::List(v) if v.is_empty() => Err("the list is empty".into()),
            Self::List(v) => Ok(v.clone()),
            Self::Range { count: 0, .. } => Err("`count` must be at least 1".into()),
            Self::Range { count, .. } if *count > MAX_RUNS => Err(format!("`count` = {count} exceeds {MAX_RUNS}")),
            Self::Range { count, first } => {
                let last =
                    first.checked_add(*count as u64 - 1).ok_or_else(|| format!("`first` = {first} + `count` = {count} overflows"))?;
                Ok((*first..=last).collect())
            }
        }
    }
}

/// What a sweep's gate is checked on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GateOn {
    /// The pooled figures of each parameter point (all of its seeds).
    #[default]
    Pooled,
    /// Every run.
    Run,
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
    /// Grid values (floats, integers, booleans, strings or arrays; an inline table
    /// under a table key sets several keys at once: `key = "tractor"`, `values =
    /// [{ speed_m_per_s = 2.0 }, { speed_control = "adaptive" }]`).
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
                // Counted in f64: a huge range would overflow the count in integers.
                let n = ((b - a) / step + RANGE_END_TOLERANCE).floor() + 1.0;
                if n > MAX_RUNS as f64 {
                    return Err(format!("`range` with `step` = {step} gives {n:.3e} values (at most {MAX_RUNS})"));
                }
                let n = n as usize;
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
    match (t.get_mut(*last), value) {
        // A table merges into the table there (an inline table of a `[[vary]]` value
        // sets several keys at once and keeps the others).
        (Some(toml::Value::Table(there)), toml::Value::Table(add)) => {
            for (k, v) in add {
                set_dotted(there, &k, v).map_err(|e| format!("`{key}`: {e}"))?;
            }
        }
        (_, value) => {
            t.insert((*last).to_owned(), value);
        }
    }
    Ok(())
}

/// Flattens nested tables to dotted leaf keys (`{bed = {length_m = 2}}` -> `bed.length_m`).
pub(crate) fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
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

/// The `point`-th point of the grid of `axes` (the values of the keys `varied`), by
/// odometer decoding: the last axis varies fastest.
pub(crate) fn grid_point(varied: &[String], axes: &[Vec<toml::Value>], point: usize) -> Vec<(String, toml::Value)> {
    let mut rest = point;
    let mut idx = vec![0; axes.len()];
    for (a, axis) in axes.iter().enumerate().rev() {
        idx[a] = rest % axis.len().max(1);
        rest /= axis.len().max(1);
    }
    varied.iter().zip(axes).zip(&idx).map(|((k, ax), &i)| (k.clone(), ax[i].clone())).collect()
}

/// The stable id of a run: `key=value` of every varied parameter, then the seed.
#[must_use]
pub fn run_key(params: &[(String, toml::Value)], seed: u64) -> String {
    let mut parts: Vec<String> = params.iter().map(|(k, v)| format!("{k}={}", value_text(v))).collect();
    parts.push(format!("seed={seed}"));
    parts.join(",")
}

/// The base scenario of the sweep or tune file `file`: `base` resolved against the file's folder, read and parsed as a table; returns the
/// folder, the table and the base's path.
pub(crate) fn load_base(file: &Path, base: &Path) -> anyhow::Result<(PathBuf, toml::Table, PathBuf)> {
    use anyhow::Context;
    let p = file.display();
    let dir = file.parent().unwrap_or(Path::new("")).to_owned();
    let base_path = dir.join(base);
    let base_text = std::fs::read_to_string(&base_path)
        .with_context(|| format!("{p}: key `base`: cannot read the base scenario {}", base_path.display()))?;
    let table: toml::Table = toml::from_str(&base_text).map_err(|e| anyhow::anyhow!("{p}: base scenario {}: {e}", base_path.display()))?;
    Ok((dir, table, base_path))
}

/// The scenario table and path named by a value of the `scenario` axis (a path
/// relative to the sweep file's folder).
pub(crate) fn scenario_base(dir: &Path, v: &toml::Value) -> Result<(toml::Table, PathBuf), String> {
    let rel = v.as_str().ok_or("a `scenario` value is the path of a scenario file (a string)")?;
    let path = dir.join(rel);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read the scenario {}: {e}", path.display()))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| format!("scenario {}: {e}", path.display()))?;
    Ok((table, path))
}

/// Applies the assignments to the base scenario table and parses the result with the
/// strict schema. A float without a fraction that the schema rejects at its own key
/// (an integer field) is retried as an integer.
pub(crate) fn apply(base: &toml::Table, base_path: &Path, assignments: &[(String, toml::Value)]) -> Result<Scenario, String> {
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
        // A table merges: `a.b` keeps `c` and gains `e`.
        let add: toml::Table = toml::from_str("e = 1").unwrap();
        set_dotted(&mut t, "a.b", toml::Value::Table(add)).unwrap();
        assert_eq!((t["a"]["b"]["c"].as_integer(), t["a"]["b"]["e"].as_integer()), (Some(3), Some(1)));
    }
}
