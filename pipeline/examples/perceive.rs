//! `cargo run -p pipeline --example perceive -- FRAMES_DIR CALIB OUT [pipeline.toml]`:
//! the offline runner without the harvest-twin binary.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, clippy::print_stdout)]

use pipeline::offline::{PerceiveOptions, load_config, perceive_folder};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        eprintln!("usage: perceive FRAMES_DIR CALIB OUT [pipeline.toml]");
        std::process::exit(2);
    }
    let mut opts = PerceiveOptions::new(a[1].clone().into(), a[2].clone().into(), a[3].clone().into());
    if let Some(c) = a.get(4) {
        opts.config = load_config(std::path::Path::new(c)).unwrap();
    }
    opts.overlay_every = std::env::var("OVERLAY_EVERY").ok().and_then(|v| v.parse().ok()).unwrap_or(10);
    match perceive_folder(&opts) {
        Ok(r) => println!(
            "{}/{} frames, {} targets, {} tracks, timing {:?}",
            r.frames_ok,
            r.frames_total,
            r.tracks.targets.len(),
            r.tracks.tracks.len(),
            r.tracks.timing_ms
        ),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
