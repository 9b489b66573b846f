//! `pipeline::offline::read_times` on an arbitrary file: returns, errors say something,
//! and every accepted time is finite.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

fn times_path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("harvest-twin-fuzz-times-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join("times.csv")
    })
}

fuzz_target!(|data: &[u8]| {
    let path = times_path();
    std::fs::write(path, data).expect("write times.csv");
    match pipeline::offline::read_times(path) {
        Ok(times) => assert!(times.values().all(|t| t.is_finite()), "non-finite time accepted: {times:?}"),
        Err(e) => assert!(!e.to_string().is_empty(), "empty error message"),
    }
});
