//! What the commands' arguments share: creating the output folder (the `--shard`
//! parser is [`super::shard`]).

use std::path::Path;

use anyhow::{Context, Result};

/// Creates an output folder.
pub(crate) fn create_out(out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))
}
