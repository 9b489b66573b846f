//! The files the commands share: ground truth ([`ground_truth`]), the true calibration
//! TOML ([`calibration`]), fast PNG encoding of the rendered images ([`png`]), the one
//! resumable JSONL log of sweeps and datasets ([`jsonl`]), MCAP recordings with
//! Foxglove's schemas ([`mcap_out`]), output folders that are locked and never
//! half-written ([`out_dir`]), and replacing a file atomically ([`write_atomic`]).

use std::path::Path;

use anyhow::{Context, Result};

pub mod calibration;
pub mod ground_truth;
pub mod jsonl;
pub mod mcap_out;
pub mod out_dir;
pub mod png;

/// Writes a file through a temporary file and a rename.
///
/// # Errors
/// The temporary file cannot be written or renamed; the error names it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    // Unique per process, so that two writers of one file never share a temporary.
    let name = path.file_name().map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}
