//! Stage 3–5 variants replayed on the same kept closed-loop runs, pooled over seeds: a
//! quicker loop than `harvest-twin tune` while a change is being developed (no held-out
//! seeds, no report; `tune` is what reports).
//!
//!   cargo run --release -p scenarios --example replay_lab -- SCENARIO FIRST_SEED COUNT \
//!       'name;hypotheses.max_shared_blobs=2;decision.edge_sigma_k=1' ...
//!
//! After the variants given, more are read from standard input, one a line, until its
//! end (the runs stay kept: `tail -f variants.txt | replay_lab ...`).

use anyhow::{Context, Result, anyhow};
use scenarios::closed_loop::replay::KeptRun;
use std::collections::BTreeMap;

fn apply(config: &pipeline::PipelineConfig, sets: &[&str]) -> Result<pipeline::PipelineConfig> {
    let mut table: toml::Table = toml::Table::try_from(config)?;
    for kv in sets {
        let (k, v) = kv.split_once('=').ok_or_else(|| anyhow!("{kv}: not key=value"))?;
        let doc: toml::Table = format!("v = {v}").parse().with_context(|| kv.to_string())?;
        scenarios::sweep::file::set_dotted(&mut table, k, doc["v"].clone()).map_err(|e| anyhow!("{kv}: {e}"))?;
    }
    Ok(table.try_into()?)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path, first, count, variants @ ..] = args.as_slice() else {
        anyhow::bail!("usage: replay_lab SCENARIO FIRST_SEED COUNT 'name;key=value;...'...");
    };
    let mut scenario = scenarios::Scenario::load(std::path::Path::new(path))?;
    scenario.run.pipeline_latency_s = Some(0.02);
    let (first, count): (u64, u64) = (first.parse()?, count.parse()?);
    let mut runs = Vec::new();
    for seed in first..first + count {
        scenario.run.seed = seed;
        runs.push(KeptRun::new(&scenario, false)?);
        eprintln!("seed {seed} kept");
    }
    let mut all = vec!["base".to_string()];
    all.extend(variants.iter().cloned());
    let stdin = std::io::stdin().lines().map_while(Result::ok).filter(|l| !l.trim().is_empty());
    for v in all.into_iter().chain(stdin) {
        let v = v.trim();
        let mut parts = v.split(';');
        let name = parts.next().unwrap_or("?");
        let sets: Vec<&str> = parts.filter(|s| !s.is_empty()).collect();
        let config = match apply(&scenario.pipeline, &sets) {
            Ok(c) => c,
            Err(e) => {
                println!("{name}: {e:#}");
                continue;
            }
        };
        // Spears lost at the decision, by the valid track's last height against the window.
        let mut decision: BTreeMap<&str, usize> = BTreeMap::new();
        let mut reports = Vec::new();
        for r in &runs {
            let p = r.replay(&config)?.perception;
            for m in p.failures.iter().flat_map(|f| &f.missed).filter(|m| m.lost_at == "decision") {
                let w = (config.decision.min_height_m, config.decision.max_height_m);
                let kind = match m.trace.valid_track_height_m {
                    None => "no_track_height",
                    Some(0.0) => "never_measured",
                    Some(h) if h <= w.0 => "short",
                    Some(h) if h >= w.1 => "tall",
                    Some(_) => "in_window",
                };
                *decision.entry(kind).or_default() += 1;
            }
            reports.push(serde_json::json!({ "perception": p }));
        }
        // Pooled as sweeps and tunes pool (Wilson intervals).
        let refs: Vec<&serde_json::Value> = reports.iter().collect();
        let mut q = scenarios::sweep::points::pool_point(name.to_string(), serde_json::Map::new(), 0, &refs).perception;
        q.missed_by_stage.retain(|_, c| *c > 0);
        q.false_by_kind.retain(|_, c| *c > 0);
        let pct = |v: f64| 100.0 * v;
        println!(
            "{name:<24} recall {}/{} = {:.1} % ({:.0}-{:.0})  precision {}/{} = {:.1} % ({:.0}-{:.0})  height RMSE {}  missed {:?} decision {decision:?} false {:?}  [{}]",
            q.matched,
            q.harvestable,
            pct(q.recall),
            pct(q.recall_ci95[0]),
            pct(q.recall_ci95[1]),
            q.matched,
            q.targets,
            pct(q.precision),
            pct(q.precision_ci95[0]),
            pct(q.precision_ci95[1]),
            q.height_rmse_mm.map_or_else(|| "-".to_string(), |h| format!("{h:.2} mm")),
            q.missed_by_stage,
            q.false_by_kind,
            sets.join(" ")
        );
    }
    Ok(())
}
