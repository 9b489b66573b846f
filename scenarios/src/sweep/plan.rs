//! A sweep expanded into its runs (every point of the grid with every seed, each
//! parsed into its scenario before anything runs) and `sweep.json`, the plan that
//! identifies the sweep in its output folder.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};

use crate::closed_loop::Perception;
use crate::gate::Gate;
use crate::scenario::Scenario;
use crate::sweep::file::{
    GateOn, MAX_RUNS, SCENARIO_KEY, SweepFile, Vary, apply, flatten, grid_point, load_base, run_key, scenario_base, toml_to_json,
    value_text,
};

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

impl Sweep {
    /// Loads a sweep file, expands it and parses every run's scenario.
    ///
    /// # Errors
    /// Naming the sweep file and the key: syntax, unknown keys, a base scenario that
    /// cannot be read, a dotted key or value the scenario schema rejects, duplicate
    /// runs, or too many runs.
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_subset(path, false)
    }

    /// As [`Sweep::load`]; with `quick`, the sweep's `[quick]` subset (an error naming
    /// the file when it has none).
    ///
    /// # Errors
    /// As [`Sweep::load`].
    pub fn load_subset(path: &Path, quick: bool) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read sweep file {}", path.display()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let file: SweepFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            let hint = if key == "held_out_seeds" || key == "tuning_seeds" { " (a tune file: `harvest-twin tune`)" } else { "" };
            anyhow!("{}: key `{key}`: {}{hint}", path.display(), e.into_inner().message())
        })?;
        let p = path.display();
        file.gate.validate().map_err(|m| anyhow!("{p}: {m}"))?;
        let mut file = file;
        if quick {
            let q = file.quick.clone().ok_or_else(|| anyhow!("{p}: --quick needs a [quick] table in the sweep file"))?;
            if let Some(seeds) = q.seeds {
                file.seeds = Some(seeds);
            }
            for (k, values) in q.values {
                let vary =
                    file.vary.iter_mut().find(|v| v.key == k).ok_or_else(|| anyhow!("{p}: [quick] values key `{k}` is not varied"))?;
                *vary = Vary { key: k, values: Some(values), range: None, step: None, samples: None };
            }
        }
        let (dir, base, base_path) = load_base(path, &file.base)?;
        let mut set = Vec::new();
        flatten("", &file.set, &mut set);
        let reserved = |k: &str| k == "run.seed" || k == "run" || k == "name";
        for (k, _) in &set {
            if reserved(k) {
                bail!("{p}: [set] key `{k}`: set seeds with the sweep's `seeds` key, the name with its `name`");
            }
        }
        // The keys together (some only make sense together, e.g. `robot.count` and
        // `robot.mounts_m`); when they fail, the first key that fails alone is named.
        let with_set = match apply(&base, &base_path, &set) {
            Ok(s) => s,
            Err(all) => {
                for (k, v) in &set {
                    apply(&base, &base_path, &[(k.clone(), v.clone())])
                        .map_err(|e| anyhow!("{p}: [set] key `{k}` = {}: {e}", value_text(v)))?;
                }
                bail!("{p}: [set]: {all}");
            }
        };
        let mut axes: Vec<Vec<toml::Value>> = Vec::new();
        let mut varied: Vec<String> = Vec::new();
        let mut bases: BTreeMap<String, (toml::Table, PathBuf)> = BTreeMap::new();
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
            if k == SCENARIO_KEY {
                for v in &values {
                    let (b, bp) = scenario_base(&dir, v).map_err(|e| anyhow!("{p}: [[vary]] key `{k}` = {}: {e}", value_text(v)))?;
                    apply(&b, &bp, &set).map_err(|e| anyhow!("{p}: [[vary]] key `{k}` = {}: {e}", value_text(v)))?;
                }
                bases.extend(values.iter().map(|v| (value_text(v), scenario_base(&dir, v))).filter_map(|(t, r)| r.ok().map(|r| (t, r))));
                axes.push(values);
                varied.push(k.clone());
                continue;
            }
            for v in &values {
                let mut a = set.clone();
                a.push((k.clone(), v.clone()));
                apply(&base, &base_path, &a).map_err(|e| anyhow!("{p}: [[vary]] key `{k}` = {}: {e}", value_text(v)))?;
            }
            axes.push(values);
            varied.push(k.clone());
        }
        let seeds = match &file.seeds {
            Some(s) => s.list().map_err(|e| anyhow!("{p}: key `seeds`: {e}"))?,
            None => vec![with_set.run.seed],
        };
        let points = axes.iter().try_fold(1usize, |n, a| n.checked_mul(a.len())).unwrap_or(usize::MAX);
        if points.saturating_mul(seeds.len()) > MAX_RUNS {
            bail!("{p}: the sweep expands to more than {MAX_RUNS} runs");
        }
        let mut runs = Vec::with_capacity(points * seeds.len());
        let mut keys = BTreeSet::new();
        for point in 0..points {
            let params = grid_point(&varied, &axes, point);
            let mut a = set.clone();
            a.extend(params.iter().filter(|(k, _)| k != SCENARIO_KEY).cloned());
            let (b, bp) = params
                .iter()
                .find(|(k, _)| k == SCENARIO_KEY)
                .and_then(|(_, v)| bases.get(&value_text(v)))
                .map_or((&base, &base_path), |(b, bp)| (b, bp));
            let scenario = apply(b, bp, &a).map_err(|e| anyhow!("{p}: point {}: {e}", run_key(&params, seeds[0])))?;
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
            gate_on: self.file.gate_on,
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
    /// What the gate is checked on.
    #[serde(default)]
    pub gate_on: GateOn,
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
            && self.gate_on == other.gate_on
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
