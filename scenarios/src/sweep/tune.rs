//! `harvest-twin tune TUNE.toml --out DIR`: the perception's thresholds searched on one
//! set of seeds and the chosen setting reported on a disjoint set, so that a team sees
//! whether its tuning holds on beds it was not tuned on.
//!
//! A tune file (TOML, strict) is a sweep file over `pipeline.hypotheses.*`,
//! `pipeline.tracking.*` and `pipeline.decision.*` keys with two sets of seeds:
//!
//! ```toml
//! name = "thresholds"
//! base = "../scenarios/default.toml"      # relative to the tune file
//! tuning_seeds = { count = 8, first = 2 } # or a list
//! held_out_seeds = [20, 21, 22]           # disjoint from the tuning seeds
//! min_precision = 0.98                    # the choice's precision floor (default 0.98)
//! [set]                                   # fixed overrides of every run (any key)
//! "run.pipeline_latency_s" = 0.02
//! [[vary]]                                # the grid, as in a sweep
//! key = "pipeline.hypotheses.probability_threshold"
//! values = [0.2, 0.3, 0.4]
//! ```
//!
//! Each seed's bed is run once in the closed loop with the base configuration (the
//! scenario with `[set]`), keeping the ground steps; every point of the grid is then
//! replayed on them ([`crate::closed_loop::replay`]: stages 3–5 only, about 0.5 s of
//! wall time for a 5 m bed against 36 s for its closed loop) and scored against the bed. A replay of the base configuration must
//! give the closed loop's own targets (checked on every seed). Only one seed's steps are
//! held at a time (about 270 MB for a 5 m bed at 1 m/s).
//!
//! The choice, on the tuning seeds' pooled figures only: the highest recall among the
//! points whose precision is at least `min_precision`, ties to the higher precision,
//! then to the earlier point; when no point reaches the floor, the highest precision.
//! Every point is also scored on the held-out seeds, so the table shows whether the
//! ranking holds, but nothing there feeds the choice.
//!
//! Outputs in DIR: `tune.json` (every point's pooled figures on both sets, the base
//! configuration's, the choice and why), `tuned.toml` (the chosen `PipelineConfig`,
//! whole: `harvest-twin perceive --config`, or a scenario's `[pipeline]`), `tune.md`
//! (the table) and `recall_precision.svg` (the tuning seeds' points, the front and the
//! choice).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::closed_loop::replay::KeptRun;
use crate::scenario::Scenario;
use crate::sweep::file::{Seeds, Vary, apply, flatten, grid_point, load_base, value_text};
use crate::sweep::pareto::{Dot, Pareto, ParetoSpec, draw_pareto, pareto_front};
use crate::sweep::points::{PooledPerception, pool_point};

/// The sections of `[pipeline]` a tune may vary: those that act on the ground images.
pub const TUNABLE_PREFIXES: [&str; 3] = ["pipeline.hypotheses.", "pipeline.tracking.", "pipeline.decision."];

/// Most grid points a tune may have.
pub const MAX_POINTS: usize = 10_000;

/// A tune file, as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneFile {
    /// Short name used in reports.
    #[serde(default)]
    pub name: String,
    /// What the tune is for.
    #[serde(default)]
    pub description: String,
    /// The base scenario, relative to the tune file.
    pub base: PathBuf,
    /// Seeds the choice is made on.
    pub tuning_seeds: Seeds,
    /// Seeds the choice is reported on (disjoint from `tuning_seeds`).
    pub held_out_seeds: Seeds,
    /// The chosen point's pooled precision on the tuning seeds is at least this, in [0, 1].
    #[serde(default = "default_min_precision")]
    pub min_precision: f64,
    /// Seed of the random samples of `samples` axes.
    #[serde(default = "default_axis_seed")]
    pub seed: u64,
    /// Fixed overrides by dotted key, applied to every run.
    #[serde(default)]
    pub set: toml::Table,
    /// The varied thresholds, one axis each.
    #[serde(default)]
    pub vary: Vec<Vary>,
}

fn default_min_precision() -> f64 {
    0.98
}

fn default_axis_seed() -> u64 {
    1
}

/// One point of the grid.
#[derive(Debug, Clone)]
pub struct TunePoint {
    /// `key=value` of its varied thresholds.
    pub key: String,
    /// The varied thresholds.
    pub params: Vec<(String, toml::Value)>,
    /// Its configuration.
    pub config: pipeline::PipelineConfig,
}

/// A loaded and expanded tune.
#[derive(Debug, Clone)]
pub struct Tune {
    /// The tune file.
    pub path: PathBuf,
    /// Its contents.
    pub file: TuneFile,
    /// The base scenario with `[set]` (its `run.seed` replaced per seed).
    pub scenario: Scenario,
    /// The tuning seeds.
    pub tuning_seeds: Vec<u64>,
    /// The held-out seeds.
    pub held_out_seeds: Vec<u64>,
    /// The grid, in expansion order (the first axis varies slowest).
    pub points: Vec<TunePoint>,
}

impl Tune {
    /// Loads a tune file and expands its grid, parsing every point's scenario.
    ///
    /// # Errors
    /// Naming the file and the key: syntax, unknown keys, an unreadable base scenario,
    /// a key outside [`TUNABLE_PREFIXES`] in `[[vary]]`, a value the schema rejects,
    /// overlapping or empty seed sets, `min_precision` outside [0, 1], too many points.
    pub fn load(path: &Path) -> Result<Self> {
        let p = path.display();
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read tune file {p}"))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| anyhow!("{p}: {e}"))?;
        let file: TuneFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            anyhow!("{p}: key `{key}`: {}", e.into_inner().message())
        })?;
        if !(0.0..=1.0).contains(&file.min_precision) {
            bail!("{p}: key `min_precision` = {}: must be in [0, 1]", file.min_precision);
        }
        let tuning_seeds = file.tuning_seeds.list().map_err(|e| anyhow!("{p}: key `tuning_seeds`: {e}"))?;
        let held_out_seeds = file.held_out_seeds.list().map_err(|e| anyhow!("{p}: key `held_out_seeds`: {e}"))?;
        if let Some(s) = held_out_seeds.iter().find(|s| tuning_seeds.contains(s)) {
            bail!("{p}: key `held_out_seeds`: seed {s} is also a tuning seed (the two sets must be disjoint)");
        }
        let (_, base, base_path) = load_base(path, &file.base)?;
        let mut set = Vec::new();
        flatten("", &file.set, &mut set);
        if let Some((k, _)) = set.iter().find(|(k, _)| k == "run.seed" || k == "name") {
            bail!("{p}: [set] key `{k}`: seeds are the tune's `tuning_seeds` and `held_out_seeds`");
        }
        let scenario = apply(&base, &base_path, &set).map_err(|e| anyhow!("{p}: [set]: {e}"))?;
        if file.vary.is_empty() {
            bail!("{p}: no [[vary]] axis: a tune needs thresholds to search");
        }
        let mut axes = Vec::new();
        let mut varied: Vec<String> = Vec::new();
        for (i, vary) in file.vary.iter().enumerate() {
            let k = &vary.key;
            if !TUNABLE_PREFIXES.iter().any(|pre| k.starts_with(pre)) {
                bail!(
                    "{p}: [[vary]] key `{k}`: a tune varies only {} keys (the replay starts from the ground images; vary other keys with `harvest-twin sweep`)",
                    TUNABLE_PREFIXES.map(|s| format!("{s}*")).join(", ")
                );
            }
            if varied.contains(k) || set.iter().any(|(s, _)| s == k) {
                bail!("{p}: [[vary]] key `{k}` is varied twice or also in [set]");
            }
            axes.push(vary.values(file.seed, i).map_err(|e| anyhow!("{p}: [[vary]] key `{k}`: {e}"))?);
            varied.push(k.clone());
        }
        let n = axes.iter().try_fold(1usize, |n, a| n.checked_mul(a.len())).unwrap_or(usize::MAX);
        if n > MAX_POINTS {
            bail!("{p}: the grid has {n} points (at most {MAX_POINTS})");
        }
        let points = (0..n)
            .map(|i| {
                let params = grid_point(&varied, &axes, i);
                let key = params.iter().map(|(k, v)| format!("{k}={}", value_text(v))).collect::<Vec<_>>().join(",");
                let mut a = set.clone();
                a.extend(params.iter().cloned());
                let s = apply(&base, &base_path, &a).map_err(|e| anyhow!("{p}: point {key}: {e}"))?;
                Ok(TunePoint { key, params, config: s.pipeline })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { path: path.to_owned(), file, scenario, tuning_seeds, held_out_seeds, points })
    }
}

/// One point's (or the base configuration's) pooled figures on both seed sets.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointResult {
    /// `key=value` of its varied thresholds (`base` for the base configuration).
    pub key: String,
    /// The varied thresholds.
    pub params: serde_json::Map<String, serde_json::Value>,
    /// Pooled over the tuning seeds.
    pub tuning: PooledPerception,
    /// Pooled over the held-out seeds.
    pub held_out: PooledPerception,
}

/// `tune.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneReport {
    /// The tune's name.
    pub name: String,
    /// What it is for.
    pub description: String,
    /// The tuning seeds.
    pub tuning_seeds: Vec<u64>,
    /// The held-out seeds.
    pub held_out_seeds: Vec<u64>,
    /// The precision floor of the choice.
    pub min_precision: f64,
    /// The base configuration (the scenario with `[set]`).
    pub base: PointResult,
    /// Every point of the grid.
    pub points: Vec<PointResult>,
    /// Index of the chosen point in `points`.
    pub chosen: usize,
    /// Why it was chosen.
    pub chosen_because: String,
    /// Wall time, s.
    pub wall_s: f64,
}

/// Options of [`run_tune`].
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// The tune file.
    pub tune: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Threads for the replays.
    pub jobs: usize,
    /// Progress bars.
    pub progress: bool,
    /// Replace a folder that holds something else.
    pub force: bool,
}

/// The pooled perception of per-seed reports.
fn pool(reports: &[serde_json::Value]) -> PooledPerception {
    let wrapped: Vec<serde_json::Value> = reports.iter().map(|r| serde_json::json!({ "perception": r })).collect();
    let refs: Vec<&serde_json::Value> = wrapped.iter().collect();
    pool_point(String::new(), serde_json::Map::new(), 0, &refs).perception
}

/// Per seed of `seeds`: the closed loop with the base configuration, checked, then every
/// configuration of `configs` replayed on its steps; per configuration, the seeds'
/// perception reports (as JSON).
fn score_on(
    tune: &Tune,
    seeds: &[u64],
    configs: &[&pipeline::PipelineConfig],
    what: &str,
    progress: bool,
) -> Result<Vec<Vec<serde_json::Value>>> {
    let mut per_config = vec![Vec::with_capacity(seeds.len()); configs.len()];
    let bar = crate::progress::bar(progress, (seeds.len() * (configs.len() + 1)) as u64, what);
    for &seed in seeds {
        let mut scenario = tune.scenario.clone();
        scenario.run.seed = seed;
        bar.set_message(format!("{what}: seed {seed}, closed loop"));
        let kept = KeptRun::new(&scenario, false).with_context(|| format!("{what} seed {seed}: the closed loop"))?;
        kept.check()?;
        bar.inc(1);
        bar.set_message(format!("{what}: seed {seed}, {} replays", configs.len()));
        let reports = configs
            .par_iter()
            .map(|c| {
                let r = kept.replay(c).with_context(|| format!("{what} seed {seed}: replay"));
                bar.inc(1);
                r.and_then(|r| serde_json::to_value(&r.perception).context("perception report as JSON"))
            })
            .collect::<Result<Vec<_>>>()?;
        for (all, r) in per_config.iter_mut().zip(reports) {
            all.push(r);
        }
    }
    bar.finish_and_clear();
    Ok(per_config)
}

/// The chosen point of `tuning` (pooled per point) and why (module docs).
#[must_use]
pub fn choose(tuning: &[&PooledPerception], keys: &[&str], min_precision: f64) -> Option<(usize, String)> {
    let better = |a: &PooledPerception, b: &PooledPerception| (a.recall, a.precision) > (b.recall, b.precision);
    let qualified: Vec<usize> = (0..tuning.len()).filter(|&i| tuning[i].precision >= min_precision).collect();
    if let Some(&first) = qualified.first() {
        let best = qualified.iter().copied().fold(first, |b, i| if better(tuning[i], tuning[b]) { i } else { b });
        let t = tuning[best];
        return Some((
            best,
            format!(
                "{}: the highest recall on the tuning seeds ({:.3}) of the {} points with precision >= {min_precision} (its precision {:.3})",
                keys[best],
                t.recall,
                qualified.len(),
                t.precision
            ),
        ));
    }
    let best = (0..tuning.len()).fold(None, |b: Option<usize>, i| match b {
        Some(b) if (tuning[b].precision, tuning[b].recall) >= (tuning[i].precision, tuning[i].recall) => Some(b),
        _ => Some(i),
    })?;
    Some((
        best,
        format!(
            "{}: no point reaches precision {min_precision} on the tuning seeds; the highest precision ({:.3}, recall {:.3})",
            keys[best], tuning[best].precision, tuning[best].recall
        ),
    ))
}

/// Runs a tune and writes its outputs.
///
/// # Errors
/// The tune file (see [`Tune::load`]), a closed loop or replay that fails, a replay
/// check that fails, the output folder.
pub fn run_tune(opts: &TuneOptions) -> Result<TuneReport> {
    let started = Instant::now();
    let tune = Tune::load(&opts.tune)?;
    let staged = crate::io::out_dir::Staged::begin(&opts.out, crate::io::out_dir::Kind::Tune, &[&opts.tune], opts.force)?;
    let pool_threads = rayon::ThreadPoolBuilder::new().num_threads(opts.jobs.max(1)).build().context("cannot start the replay threads")?;
    let mut configs: Vec<&pipeline::PipelineConfig> = vec![&tune.scenario.pipeline];
    configs.extend(tune.points.iter().map(|p| &p.config));
    let (tuning, held_out) = pool_threads.install(|| -> Result<_> {
        let t = score_on(&tune, &tune.tuning_seeds, &configs, "tuning", opts.progress)?;
        let h = score_on(&tune, &tune.held_out_seeds, &configs, "held-out", opts.progress)?;
        Ok((t, h))
    })?;
    let result = |i: usize, key: &str, params: &[(String, toml::Value)]| PointResult {
        key: key.to_owned(),
        params: params.iter().map(|(k, v)| (k.clone(), crate::sweep::file::toml_to_json(v))).collect(),
        tuning: pool(&tuning[i]),
        held_out: pool(&held_out[i]),
    };
    let base = result(0, "base", &[]);
    let points: Vec<PointResult> = tune.points.iter().enumerate().map(|(i, p)| result(i + 1, &p.key, &p.params)).collect();
    let keys: Vec<&str> = points.iter().map(|p| p.key.as_str()).collect();
    let (chosen, chosen_because) =
        choose(&points.iter().map(|p| &p.tuning).collect::<Vec<_>>(), &keys, tune.file.min_precision).context("the grid is empty")?;
    let report = TuneReport {
        name: tune.file.name.clone(),
        description: tune.file.description.clone(),
        tuning_seeds: tune.tuning_seeds.clone(),
        held_out_seeds: tune.held_out_seeds.clone(),
        min_precision: tune.file.min_precision,
        base,
        points,
        chosen,
        chosen_because,
        wall_s: started.elapsed().as_secs_f64(),
    };
    write_outputs(staged.dir(), &tune, &report)?;
    staged.commit()?;
    Ok(report)
}

/// `tune.json`, `tuned.toml`, `tune.md` and `recall_precision.svg` into `dir`.
fn write_outputs(dir: &Path, tune: &Tune, report: &TuneReport) -> Result<()> {
    let write = |name: &str, bytes: &[u8]| crate::io::write_atomic(&dir.join(name), bytes);
    write("tune.json", &serde_json::to_vec_pretty(report)?)?;
    let chosen = &tune.points[report.chosen];
    let toml_text = toml::to_string(&chosen.config).context("the chosen configuration as TOML")?;
    let header = format!(
        "# The pipeline configuration `harvest-twin tune {}` chose: {}\n# (harvest-twin perceive --config FILE, or a scenario's [pipeline] section)\n",
        tune.path.display(),
        report.chosen_because
    );
    write("tuned.toml", format!("{header}{toml_text}").as_bytes())?;
    write("tune.md", markdown(report).as_bytes())?;
    draw_pareto(&pareto(report), &dir.join("recall_precision.svg"))
}

/// A row's figures: recall and precision with their intervals, the RMSEs.
fn cells(p: &PooledPerception) -> String {
    let mm = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.2}"));
    format!(
        "{}/{} = {:.1} % ({:.0}–{:.0}) | {}/{} = {:.1} % ({:.0}–{:.0}) | {} | {}",
        p.matched,
        p.harvestable,
        100.0 * p.recall,
        100.0 * p.recall_ci95[0],
        100.0 * p.recall_ci95[1],
        p.matched,
        p.targets,
        100.0 * p.precision,
        100.0 * p.precision_ci95[0],
        100.0 * p.precision_ci95[1],
        mm(p.localisation_rmse_mm),
        mm(p.height_rmse_mm)
    )
}

/// `tune.md`: the choice, then base and every point on both seed sets, a column per
/// varied key (without its `pipeline.` prefix).
#[must_use]
pub fn markdown(r: &TuneReport) -> String {
    let seeds = |s: &[u64]| s.iter().map(u64::to_string).collect::<Vec<_>>().join(", ");
    let mut out = format!(
        "# Tune `{}`\n\n{}\n\nTuning seeds: {}. Held-out seeds: {}.\n\nChosen: {}\n\n",
        r.name,
        r.description,
        seeds(&r.tuning_seeds),
        seeds(&r.held_out_seeds),
        r.chosen_because
    );
    let keys: Vec<&String> = r.points.first().map(|p| p.params.keys().collect()).unwrap_or_default();
    let head: Vec<&str> = keys.iter().map(|k| k.strip_prefix("pipeline.").unwrap_or(k)).collect();
    out.push_str(&format!(
        "| point | {} | seeds | recall | precision | loc. RMSE mm | height RMSE mm |\n|{}\n",
        head.join(" | "),
        "---|".repeat(head.len() + 6)
    ));
    let mut row = |name: &str, p: &PointResult| {
        let values: Vec<String> = keys.iter().map(|k| p.params.get(*k).map_or_else(String::new, ToString::to_string)).collect();
        out.push_str(&format!("| {name} | {} | tuning | {} |\n", values.join(" | "), cells(&p.tuning)));
        out.push_str(&format!("| |{} held-out | {} |\n", " |".repeat(keys.len()), cells(&p.held_out)));
    };
    row("base", &r.base);
    for (i, p) in r.points.iter().enumerate() {
        let name = if i == r.chosen { format!("**{i} (chosen)**") } else { i.to_string() };
        row(&name, p);
    }
    out
}

/// The tuning seeds' points as a recall–precision Pareto plot with the choice marked.
fn pareto(r: &TuneReport) -> Pareto {
    let dots: Vec<Dot> = r
        .points
        .iter()
        .map(|p| Dot {
            key: p.key.clone(),
            x: p.tuning.recall,
            y: p.tuning.precision,
            x_ci: p.tuning.recall_ci95,
            y_ci: p.tuning.precision_ci95,
            per_seed: p.tuning.harvestable as f64 / r.tuning_seeds.len().max(1) as f64,
        })
        .collect();
    let front = pareto_front(&dots.iter().map(|d| (d.x, d.y)).collect::<Vec<_>>());
    Pareto {
        spec: ParetoSpec {
            file: "recall_precision.svg",
            title: "tune: recall vs precision on the tuning seeds (pooled per point)",
            x_label: "recall",
            y_label: "precision",
        },
        dots,
        front,
        best: Some(r.chosen),
        best_text: r.chosen_because.clone(),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn pooled(matched: usize, harvestable: usize, targets: usize) -> PooledPerception {
        let r = serde_json::json!({"matched": matched, "harvestable": harvestable, "targets": targets});
        pool(&[r])
    }

    #[test]
    fn the_choice_is_the_highest_recall_above_the_precision_floor() {
        // b has the highest recall but precision 0.9; c beats a on recall above the floor.
        let pts = [pooled(80, 100, 80), pooled(99, 100, 110), pooled(90, 100, 91), pooled(90, 100, 90)];
        let refs: Vec<&PooledPerception> = pts.iter().collect();
        let (i, why) = choose(&refs, &["a", "b", "c", "d"], 0.98).unwrap();
        // c and d tie on recall; d has the higher precision.
        assert_eq!(i, 3, "{why}");
        assert!(why.starts_with("d: the highest recall") && why.contains("of the 3 points"), "{why}");
        // No point reaches 0.999 but a and d (precision 1): the higher recall of those two.
        let (i, _) = choose(&refs, &["a", "b", "c", "d"], 0.999).unwrap();
        assert_eq!(i, 3);
        // None reaches the floor: the highest precision.
        let low = [pooled(50, 100, 60), pooled(60, 100, 65)];
        let refs: Vec<&PooledPerception> = low.iter().collect();
        let (i, why) = choose(&refs, &["x", "y"], 0.98).unwrap();
        assert_eq!(i, 1, "{why}");
        assert!(why.contains("no point reaches"), "{why}");
        assert!(choose(&[], &[], 0.9).is_none());
    }

    #[test]
    fn the_table_has_a_column_per_varied_key_and_marks_the_choice() {
        let point = |v: f64, m: usize| PointResult {
            key: format!("pipeline.decision.max_tilt_rad={v}"),
            params: [("pipeline.decision.max_tilt_rad".to_owned(), serde_json::json!(v))].into_iter().collect(),
            tuning: pooled(m, 10, m),
            held_out: pooled(m, 12, m + 1),
        };
        let r = TuneReport {
            name: "t".into(),
            description: String::new(),
            tuning_seeds: vec![1],
            held_out_seeds: vec![2],
            min_precision: 0.9,
            base: PointResult { key: "base".into(), params: serde_json::Map::new(), ..point(0.0, 7) },
            points: vec![point(0.35, 8), point(1.0, 9)],
            chosen: 1,
            chosen_because: "why".into(),
            wall_s: 1.0,
        };
        let md = markdown(&r);
        let rows: Vec<&str> = md.lines().filter(|l| l.starts_with('|')).collect();
        assert!(rows[0].starts_with("| point | decision.max_tilt_rad | seeds |"), "{}", rows[0]);
        // Header, rule, and two rows (tuning, held-out) each for the base and two points.
        assert_eq!(rows.len(), 2 + 2 * 3);
        let cells = |l: &str| l.matches('|').count();
        assert!(rows.iter().all(|l| cells(l) == cells(rows[0])), "{md}");
        assert!(rows[6].starts_with("| **1 (chosen)** | 1.0 | tuning | 9/10 "), "{}", rows[6]);
        assert!(rows[7].contains("| held-out | 9/12 "), "{}", rows[7]);
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn tune_files_are_refused_naming_the_key() {
        let dir = std::env::temp_dir().join(format!("tune_file_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write(&dir, "base.toml", "name = \"b\"\n[bed]\nlength_m = 2.0\n");
        let head = "base = \"base.toml\"\ntuning_seeds = [1, 2]\nheld_out_seeds = [3]\n";
        let ok = write(&dir, "ok.toml", &format!("{head}[[vary]]\nkey = \"pipeline.tracking.min_track_length\"\nvalues = [2, 3.0, 4]\n"));
        let t = Tune::load(&ok).unwrap();
        assert_eq!(t.points.len(), 3);
        assert_eq!(t.points[1].config.tracking.min_track_length, 3, "an integral float goes to the integer key");
        assert_eq!(t.points[1].key, "pipeline.tracking.min_track_length=3.0");
        let cases = [
            ("[[vary]]\nkey = \"pipeline.probability.gamma\"\nvalues = [1.0]\n", "a tune varies only"),
            ("[[vary]]\nkey = \"pipeline.tracking.min_track_lenght\"\nvalues = [1]\n", "min_track_lenght"),
            ("[[vary]]\nkey = \"pipeline.hypotheses.probability_threshold\"\nvalues = [-1.0]\n", "probability_threshold"),
            ("", "no [[vary]]"),
        ];
        for (body, want) in cases {
            let p = write(&dir, "bad.toml", &format!("{head}{body}"));
            let e = format!("{:#}", Tune::load(&p).unwrap_err());
            assert!(e.contains(want) && e.contains("bad.toml"), "{body}: {e}");
        }
        let overlap = write(
            &dir,
            "overlap.toml",
            "base = \"base.toml\"\ntuning_seeds = [1, 2]\nheld_out_seeds = [2]\n[[vary]]\nkey = \"pipeline.tracking.min_track_length\"\nvalues = [2]\n",
        );
        let e = format!("{:#}", Tune::load(&overlap).unwrap_err());
        assert!(e.contains("seed 2 is also a tuning seed"), "{e}");
        let floor = write(
            &dir,
            "floor.toml",
            &format!("{head}min_precision = 1.5\n[[vary]]\nkey = \"pipeline.tracking.min_track_length\"\nvalues = [2]\n"),
        );
        let e = format!("{:#}", Tune::load(&floor).unwrap_err());
        assert!(e.contains("min_precision"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
