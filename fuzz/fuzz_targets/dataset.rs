//! `DatasetConfig::load` on an arbitrary file: returns, errors say something, and an
//! accepted configuration passes its own validation again.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scenarios::dataset::DatasetConfig;
use std::path::PathBuf;
use std::sync::OnceLock;

fn config_path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("harvest-twin-fuzz-dataset-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join("dataset.toml")
    })
}

fuzz_target!(|data: &[u8]| {
    let path = config_path();
    std::fs::write(path, data).expect("write dataset config");
    match DatasetConfig::load(path) {
        Ok(cfg) => assert_eq!(cfg.validate(), Ok(()), "accepted config fails validation"),
        Err(e) => assert!(!format!("{e:#}").is_empty(), "empty error message"),
    }
});
