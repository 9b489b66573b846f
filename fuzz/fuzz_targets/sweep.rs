//! `Sweep::load` and `Sweep::load_subset(.., quick)` on an arbitrary sweep file written to
//! `DIR/sweeps/sweep.toml` beside a copy of `DIR/scenarios/default.toml`, the layout the
//! repository's sweeps expect (`base = "../scenarios/default.toml"`): returns, errors say
//! something, a loaded sweep has runs and every run's scenario is valid.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scenarios::sweep::Sweep;
use std::path::PathBuf;
use std::sync::OnceLock;

const BASE: &str = include_str!("../../scenarios/default.toml");

fn sweep_path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("harvest-twin-fuzz-sweep-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("scenarios")).expect("temp dir");
        std::fs::create_dir_all(dir.join("sweeps")).expect("temp dir");
        std::fs::write(dir.join("scenarios/default.toml"), BASE).expect("base scenario");
        dir.join("sweeps/sweep.toml")
    })
}

fuzz_target!(|data: &[u8]| {
    let path = sweep_path();
    std::fs::write(path, data).expect("write sweep file");
    for quick in [false, true] {
        match Sweep::load_subset(path, quick) {
            Ok(sweep) => {
                assert!(!sweep.runs.is_empty(), "a loaded sweep has no run");
                for run in &sweep.runs {
                    assert_eq!(run.scenario.validate(), Ok(()), "run {} has an invalid scenario", run.key);
                }
            }
            Err(e) => assert!(!format!("{e:#}").is_empty(), "empty error message"),
        }
    }
});
