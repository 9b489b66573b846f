//! The `harvest-twin sweep` command line: the shipped CI sweep (the closed loop with the
//! pipeline) passes its gate and exits 0; an impossible gate exits non-zero after writing every
//! output, naming each failed run.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sweep_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_ci_sweep_passes_its_gate() {
    let out = scratch("ci");
    let o = Command::new(env!("CARGO_BIN_EXE_harvest-twin"))
        .current_dir(repo())
        .args(["sweep", "sweeps/ci.toml", "--quiet", "--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("6 runs done") && stdout.contains("bed-metres per wall-minute") && stdout.contains("report.html"), "{stdout}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_failed_gate_exits_non_zero_after_the_outputs_are_written() {
    let dir = scratch("gate");
    std::fs::create_dir_all(&dir).unwrap();
    let sweep = dir.join("gated.toml");
    let base = repo().join("scenarios/default.toml").canonicalize().unwrap();
    let text = format!(
        "base = {:?}\nperception = \"oracle\"\n[set]\n\"bed.length_m\" = 1.5\n[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = [1.0, 2.0]\n[gate]\nthroughput_spears_per_s_min = 1000.0\n",
        base.display().to_string()
    );
    std::fs::write(&sweep, text).unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_harvest-twin")).args(["sweep", "--quiet", "--out"]).arg(&out).arg(&sweep).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    // Checked on each point's pooled figures (one seed each here).
    assert!(
        stderr.contains("FAILED point tractor.speed_m_per_s=1.0")
            && stderr.contains("FAILED point tractor.speed_m_per_s=2.0")
            && stderr.contains("throughput_spears_per_s_min"),
        "{stderr}"
    );
    for f in ["runs.jsonl", "summary.csv", "report.html", "sweep.json", "points.json", "points.csv"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // sweep-merge of the one folder reports the same failures.
    let merged = dir.join("merged");
    let o = Command::new(env!("CARGO_BIN_EXE_harvest-twin")).arg("sweep-merge").arg(&merged).arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("2 of 2 runs recorded"));
    std::fs::remove_dir_all(&dir).unwrap();
}
