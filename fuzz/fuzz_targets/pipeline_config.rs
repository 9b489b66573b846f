//! `pipeline::offline::load_config` on an arbitrary file: returns, errors say something,
//! and the ground grid of an accepted configuration is built or refused without a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pipeline::ground::GroundGrid;
use std::path::PathBuf;
use std::sync::OnceLock;

fn config_path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("harvest-twin-fuzz-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join("pipeline.toml")
    })
}

fuzz_target!(|data: &[u8]| {
    let path = config_path();
    std::fs::write(path, data).expect("write config");
    match pipeline::offline::load_config(path) {
        Ok(cfg) => {
            if let Err(e) = GroundGrid::new(&cfg.ground) {
                assert!(!e.to_string().is_empty(), "empty error message");
            }
        }
        Err(e) => assert!(!e.to_string().is_empty(), "empty error message"),
    }
});
