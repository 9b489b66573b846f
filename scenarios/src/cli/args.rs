//! What the commands' arguments share: the `--shard K/N` parser and creating the
//! output folder.

use std::path::Path;

use anyhow::{Context, Result};

/// Parses `--shard K/N`.
pub(crate) fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected K/N, e.g. 0/4"))?;
    let k: usize = k.parse().map_err(|_| format!("`{k}` is not a shard index"))?;
    let n: usize = n.parse().map_err(|_| format!("`{n}` is not a shard count"))?;
    if n == 0 || k >= n {
        return Err(format!("shard {k}/{n}: K must be in 0..N"));
    }
    Ok((k, n))
}

/// Creates an output folder.
pub(crate) fn create_out(out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))
}
