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
//! flight), and the summary, plots and report of [`report`], all written
//! from `runs.jsonl`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::gate::Gate;
use crate::io::jsonl::JsonlLog;
use crate::io::write_atomic;

pub mod capacity;
pub mod file;
pub mod pareto;
pub mod plan;
pub mod plots;
pub mod points;
pub mod records;
pub mod report;
pub mod tune;

pub use file::{
    GateOn, MAX_RUNS, Quick, RANGE_END_TOLERANCE, SCENARIO_KEY, Seeds, SweepFile, Vary, run_key, set_dotted, toml_to_json, value_text,
};
pub use plan::{Plan, PlannedRun, Run, Sweep};
pub use records::{RunRecord, read_records};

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
    /// Run the sweep file's `[quick]` subset.
    pub quick: bool,
    /// Start over in a folder that holds another sweep, another command's output or
    /// other files (refused otherwise).
    pub force: bool,
}

/// A failed gate of one run, or of the pooled figures of one parameter point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GateFailure {
    /// Run index (for a pooled failure: the point's first run).
    pub run: usize,
    /// Run key (the parameters and the seed), or the point's key.
    pub key: String,
    /// Whether the pooled figures of the point failed (not one run).
    pub pooled: bool,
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
    /// Recorded runs that failed with an error or a panic: (run index, key, error).
    pub run_errors: Vec<(usize, String, String)>,
    /// `DIR/report.html`.
    pub report: PathBuf,
}

/// Writes `DIR/sweep.json`, or checks that the one there is the same sweep (with
/// `force`, a folder of another sweep is emptied and started over).
fn check_or_write_plan(out: &Path, plan: &Plan, force: bool) -> Result<()> {
    let path = out.join("sweep.json");
    if path.exists() {
        let old = Plan::load(&path)?;
        if !old.same_sweep(plan) && force {
            crate::io::out_dir::start_over(out, crate::io::out_dir::Kind::Sweep)?;
        } else if !old.same_sweep(plan) {
            bail!(
                "{} holds another sweep (`{}` from {}, {} runs) than `{}` from {} ({} runs); use another --out, or pass --force to start it over",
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

/// The recorded runs that failed with an error or a panic, in run order.
fn run_errors(records: &[RunRecord]) -> Vec<(usize, String, String)> {
    records.iter().filter_map(|r| r.error.as_ref().map(|e| (r.run, r.key.clone(), e.clone()))).collect()
}

/// Failed gates of the records, in run order, then those of the pooled points (with
/// `gate_on = "pooled"`).
fn gate_failures(plan: &Plan, records: &[RunRecord]) -> Vec<GateFailure> {
    let mut out: Vec<GateFailure> = records
        .iter()
        .flat_map(|r| r.gates_failed.iter().map(|m| GateFailure { run: r.run, key: r.key.clone(), pooled: false, message: m.clone() }))
        .collect();
    if plan.gate_on == GateOn::Pooled {
        for (point, first_run) in points::pool_records(plan, records) {
            for m in point.gates_failed {
                out.push(GateFailure { run: first_run, key: point.key.clone(), pooled: true, message: m });
            }
        }
    }
    out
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
    let sweep = Sweep::load_subset(&opts.sweep, opts.quick)?;
    let perception = sweep.perception()?;
    let (k, n) = opts.shard;
    if n == 0 || k >= n {
        bail!("invalid shard {k}/{n}: K must be in 0..N");
    }
    let out = &opts.out;
    let _claim = crate::io::out_dir::InPlace::open(out, crate::io::out_dir::Kind::Sweep, ".lock", &[&opts.sweep], opts.force)?;
    let plan = sweep.plan();
    check_or_write_plan(out, &plan, opts.force)?;
    let runs_path = out.join("runs.jsonl");
    let (log, existing) = JsonlLog::<RunRecord>::open(&runs_path)?;
    // A pooled gate is checked once every run of a point is in; a run's record carries
    // the per-run checks only.
    let run_gate = if sweep.file.gate_on == GateOn::Run { sweep.file.gate } else { Gate::default() };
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
                let rec = records::execute(run, perception, &run_gate);
                log.append(&rec)?;
                bar.inc(1);
                Ok((rec.error.is_none(), f64::from(run.scenario.bed.length_m)))
            })
            .collect::<Result<Vec<_>>>()
    })?;
    let wall_s = wall.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let records = ordered(&plan, read_records(&runs_path, false)?, &runs_path)?;
    let report = report::write(out, &plan, &records)?;
    let bed_m = finished.iter().filter(|f| f.0).fold(0.0, |sum, f| sum + f.1);
    Ok(SweepSummary {
        planned: mine.len(),
        done: finished.len(),
        skipped,
        failed: finished.iter().filter(|f| !f.0).count(),
        bed_m,
        wall_s,
        bed_m_per_wall_min: if wall_s > 0.0 { bed_m / (wall_s / 60.0) } else { 0.0 },
        gate_failures: gate_failures(&plan, &records),
        run_errors: run_errors(&records),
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
    /// Recorded runs that failed with an error or a panic: (run index, key, error).
    pub run_errors: Vec<(usize, String, String)>,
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
    check_or_write_plan(out, &plan, false)?;
    let mut text = String::new();
    for r in &records {
        text.push_str(&serde_json::to_string(r)?);
        text.push('\n');
    }
    write_atomic(&out.join("runs.jsonl"), text.as_bytes())?;
    let report = report::write(out, &plan, &records)?;
    Ok(MergeSummary {
        planned: plan.runs.len(),
        recorded: records.len(),
        duplicates: total - records.len(),
        failed: records.iter().filter(|r| r.error.is_some()).count(),
        gate_failures: gate_failures(&plan, &records),
        run_errors: run_errors(&records),
        report,
    })
}
