//! A command whose stdout is closed by the reader (`harvest-twin ... | head -0`) still
//! writes its outputs and exits 0 instead of panicking on the summary line.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::Path;
use std::process::{Command, Stdio};

#[test]
fn a_closed_stdout_is_not_a_panic() {
    let out = std::env::temp_dir().join(format!("closed_stdout_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut child = Command::new(env!("CARGO_BIN_EXE_harvest-twin"))
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["render", "scenarios/default.toml", "--frames", "1", "--quiet", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the summary is printed.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(out.join("ground_truth.json").is_file() && out.join("frames/000000/cam0.png").is_file());
    let _ = std::fs::remove_dir_all(&out);
}
