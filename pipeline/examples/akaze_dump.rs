//! `cargo run --release -p pipeline --example akaze_dump -- IMAGE [MAX_KEYPOINTS] [REPEAT] [THRESHOLD]`:
//! AKAZE keypoints of a grey (or colour, converted) image as JSON on stdout, with the
//! wall time per call; `benches/akaze_compare.py` compares them with OpenCV's.
//! MAX_KEYPOINTS 0 (the default here) keeps all, as OpenCV does; REPEAT (default 5) calls
//! are timed after one warm-up and the median is reported; THRESHOLD defaults to
//! `AkazeConfig::default().threshold` (OpenCV's 0.001).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, clippy::print_stdout)]

use pipeline::akaze::{AkazeConfig, detect_and_describe};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let Some(path) = a.get(1) else {
        eprintln!("usage: akaze_dump IMAGE [MAX_KEYPOINTS] [REPEAT] [THRESHOLD]");
        std::process::exit(2);
    };
    let max_keypoints: usize = a.get(2).map_or(0, |v| v.parse().expect("MAX_KEYPOINTS"));
    let repeat: usize = a.get(3).map_or(5, |v| v.parse().expect("REPEAT")).max(1);
    let img = image::open(path).unwrap_or_else(|e| panic!("{path}: {e}")).to_luma8();
    let threshold: f32 = a.get(4).map_or(AkazeConfig::default().threshold, |v| v.parse().expect("THRESHOLD"));
    let cfg = AkazeConfig { max_keypoints, threshold, ..AkazeConfig::default() };
    let (kps, desc) = detect_and_describe(&img, &cfg).unwrap();
    let mut ms = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        let r = detect_and_describe(&img, &cfg).unwrap();
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        assert_eq!(r.0, kps, "results differ between calls");
    }
    ms.sort_by(f64::total_cmp);
    let out = serde_json::json!({
        "image": path,
        "width": img.width(),
        "height": img.height(),
        "threads": rayon::current_num_threads(),
        "threshold": threshold,
        "ms_median": ms[ms.len() / 2],
        "ms_min": ms[0],
        "keypoints": kps,
        "descriptors_hex": desc.iter().map(|d| d.iter().map(|b| format!("{b:02x}")).collect::<String>()).collect::<Vec<_>>(),
    });
    println!("{out}");
}
