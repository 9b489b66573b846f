//! `harvest-twin dataset`: domain-randomised synthetic training data (docs/design.md §7).
//!
//! Every sample is a short bed drawn with its own seed, seen by the three cameras at a
//! randomised rig pose, under randomised light, soil, spears and sensor. Each drawn
//! value is recorded in `manifest.jsonl`, so a model's failure can be traced to the
//! conditions that caused it. Outputs:
//! - COCO instance segmentation with keypoints: `coco/images/*.png`,
//!   `coco/annotations.json` (categories `asparagus_spear` with keypoints base and
//!   tip, and `weed`; uncompressed RLE masks from the id images; bboxes; areas; every
//!   image's intrinsics and extrinsics in a `camera` field), plus the 16-bit instance
//!   id images the masks come from (`coco/ids/*.png`);
//! - depth pairs in the NYU-style layout: `depth/rgb/*.png`, `depth/depth/*.png`
//!   (16-bit millimetres along the optical axis), `depth/intrinsics.json`;
//! - `manifest.jsonl`: one line per finished sample (id, seed, split, drawn
//!   parameters, files, per-spear ground truth). It is the resume log (a
//!   [`JsonlLog`]): a re-run skips the samples it lists, so an interruption loses at
//!   most the sample in flight, and a line torn by a crash is cut away.
//!
//! The parts: [`config`] (the configuration file), [`sample`] (each sample's draw),
//! [`write`] (rendering and writing one sample), [`blur`] (augmentation), [`coco`]
//! (the labels and the final COCO files).

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, Result, bail};
use render::Renderer;
use serde::Serialize;

use crate::dataset::write::{ManifestLine, write_sample};
use crate::io::jsonl::JsonlLog;
use crate::scenario::Scenario;

pub mod blur;
pub mod coco;
pub mod config;
pub mod sample;
mod write;

pub use coco::finalise;
pub use config::{DatasetConfig, Formats, Randomise, Range, Split};
pub use sample::{SampleParams, draw, sample_scenario, sample_seed, split_of};

/// Options of a dataset run.
pub struct DatasetRun<'a> {
    /// The configuration.
    pub config: &'a DatasetConfig,
    /// Output folder.
    pub out: &'a Path,
    /// This shard (k, n): samples with index % n == k.
    pub shard: (usize, usize),
    /// Show a progress bar.
    pub progress: bool,
    /// Stop after this many newly written samples (for tests of resumption).
    pub limit: Option<usize>,
    /// Start over in a folder that holds another configuration's dataset, another
    /// command's output or other files (refused otherwise).
    pub force: bool,
}

/// What a dataset run did.
#[derive(Debug, Serialize)]
pub struct DatasetSummary {
    /// Samples written by this run.
    pub written: usize,
    /// Samples found finished and skipped.
    pub skipped: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// Samples (three-camera frame sets with all labels) per second.
    pub samples_per_s: f64,
}

/// `DIR/dataset.json`: the configuration a dataset folder was started with, `samples`
/// aside (a re-run with more samples extends the dataset: sample i depends only on the
/// seed and i). A folder started with another configuration is refused, or emptied with
/// `force`.
fn check_or_write_config(out: &Path, cfg: &DatasetConfig, force: bool) -> Result<()> {
    let path = out.join("dataset.json");
    let mut mine = serde_json::to_value(cfg)?;
    if let Some(m) = mine.as_object_mut() {
        m.remove("samples");
    }
    // Compared as parsed from text on both sides, so that f32 values compare equal.
    let text = serde_json::to_string_pretty(&mine)? + "\n";
    let mine: serde_json::Value = serde_json::from_str(&text)?;
    if path.exists() {
        let old: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?)
                .with_context(|| format!("cannot parse {}", path.display()))?;
        if old == mine {
            return Ok(());
        }
        if !force {
            let differs: Vec<String> = match (old.as_object(), mine.as_object()) {
                (Some(a), Some(b)) => b.keys().filter(|k| a.get(*k) != b.get(*k)).cloned().collect(),
                _ => vec![],
            };
            bail!(
                "{} holds a dataset of another configuration (differs in: {}); use another --out, or pass --force to start it over",
                out.display(),
                if differs.is_empty() { "the file's layout".to_owned() } else { differs.join(", ") }
            );
        }
        crate::io::out_dir::start_over(out, crate::io::out_dir::Kind::Dataset)?;
    } else if out.join("manifest.jsonl").exists() || out.join("coco").exists() {
        // A folder from before dataset.json existed: its configuration is unknown.
        if !force {
            bail!(
                "{} holds a dataset whose configuration was not recorded; use another --out, or pass --force to start it over",
                out.display()
            );
        }
        crate::io::out_dir::start_over(out, crate::io::out_dir::Kind::Dataset)?;
    }
    crate::io::write_atomic(&path, text.as_bytes())
}

/// Generates (or resumes) a dataset.
///
/// # Errors
/// Renderer creation, bed generation or file writes; errors name the file.
pub fn run(opts: &DatasetRun<'_>) -> Result<DatasetSummary> {
    let t0 = std::time::Instant::now();
    let cfg = opts.config;
    let (k, n) = opts.shard;
    if n == 0 || k >= n {
        bail!("invalid shard {k}/{n}: K must be in 0..N");
    }
    let out = opts.out;
    let lock = if n == 1 { ".lock".to_owned() } else { format!(".lock.shard{k}of{n}") };
    let _claim = crate::io::out_dir::InPlace::open(out, crate::io::out_dir::Kind::Dataset, &lock, &[], opts.force)?;
    check_or_write_config(out, cfg, opts.force)?;
    let dirs = [
        out.join("coco/images"),
        out.join("coco/ids"),
        out.join("coco/samples"),
        out.join("depth/rgb"),
        out.join("depth/depth"),
        out.join("mcap"),
    ];
    for d in &dirs {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let manifest_path = out.join(if n == 1 { "manifest.jsonl".to_owned() } else { format!("manifest.shard{k}of{n}.jsonl") });
    let (manifest, finished) = JsonlLog::<ManifestLine>::open(&manifest_path)?;
    let done: BTreeSet<usize> = finished.iter().map(|m| m.id).collect();
    let todo: Vec<usize> = (0..cfg.samples).filter(|i| i % n == k && !done.contains(i)).collect();
    let skipped = (0..cfg.samples).filter(|i| i % n == k && done.contains(i)).count();
    let mut renderer = Renderer::new(&cfg.scene.cameras, 3)?;
    let bar = crate::progress::bar(opts.progress, todo.len() as u64, "samples");
    let mut written = 0;
    let todo: Vec<usize> = todo.into_iter().take(opts.limit.unwrap_or(usize::MAX)).collect();
    // The next sample's bed is generated on a second thread while this one renders and
    // encodes (the render and the encoders leave about half a core idle).
    let (beds_tx, beds_rx) = std::sync::mpsc::sync_channel::<Result<(usize, u64, SampleParams, Scenario, scenes::Bed)>>(1);
    std::thread::scope(|scope| -> Result<()> {
        scope.spawn(|| {
            for &index in &todo {
                let seed = sample_seed(cfg.seed, index);
                let params = draw(cfg, seed);
                let sc = sample_scenario(cfg, &params);
                let bed = scenes::generate(&sc.bed, seed).with_context(|| format!("sample {index}: generating the bed"));
                // A closed channel means the writer stopped (an error): nothing more to do.
                if beds_tx.send(bed.map(|b| (index, seed, params, sc, b))).is_err() {
                    break;
                }
            }
            drop(beds_tx);
        });
        for item in &beds_rx {
            let (index, seed, params, sc, bed) = item?;
            write_sample(cfg, out, &manifest, &mut renderer, index, seed, params, &sc, &bed)?;
            written += 1;
            bar.inc(1);
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    finalise(cfg, out)?;
    let wall_s = t0.elapsed().as_secs_f64();
    Ok(DatasetSummary { written, skipped, wall_s, samples_per_s: if wall_s > 0.0 { written as f64 / wall_s } else { 0.0 } })
}
