//! The resumable JSONL log of sweeps (`runs.jsonl`) and datasets (`manifest.jsonl`):
//! one JSON record per line, the commit point of the work it records. Each record is
//! serialised first and then appended with one `write_all` on a file opened with
//! O_APPEND, under a mutex, so a line is whole or torn (killed mid-write), never
//! interleaved. Opening the log reads the records already there and cuts a torn last
//! line back to the last complete line, so the next record starts on a fresh line.

use std::io::Write;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, anyhow, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Reads a JSONL log (a missing file is an empty log). A torn last line (killed
/// mid-write: no newline, or not JSON) is dropped, and with `repair` truncated away so
/// that appends start on a fresh line.
///
/// # Errors
/// An unreadable file, or a malformed line before the last, naming file and line.
pub fn read_records<T: DeserializeOwned>(path: &Path, repair: bool) -> Result<Vec<T>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let mut records = Vec::new();
    let mut good_end = 0;
    let mut start = 0;
    let mut line_no = 0;
    while start < bytes.len() {
        line_no += 1;
        let end = bytes[start..].iter().position(|&b| b == b'\n').map(|i| start + i + 1);
        let last = end.is_none_or(|e| e >= bytes.len());
        let line = &bytes[start..end.unwrap_or(bytes.len())];
        let parsed = if end.is_some() { serde_json::from_slice::<T>(line).map_err(|e| e.to_string()) } else { Err("no newline".into()) };
        match parsed {
            Ok(r) => {
                records.push(r);
                good_end = end.unwrap_or(bytes.len());
            }
            Err(e) if last => {
                eprintln!("warning: {}: dropping a torn last line {line_no} ({e})", path.display());
            }
            Err(e) => bail!("{}: line {line_no}: {e}", path.display()),
        }
        start = end.unwrap_or(bytes.len());
    }
    if repair && good_end < bytes.len() {
        let f = std::fs::OpenOptions::new().write(true).open(path).with_context(|| format!("cannot open {}", path.display()))?;
        f.set_len(good_end as u64).with_context(|| format!("cannot truncate {}", path.display()))?;
    }
    Ok(records)
}

/// A JSONL log of `T` records open for appending (shared by threads).
pub struct JsonlLog<T> {
    path: PathBuf,
    file: Mutex<std::fs::File>,
    record: PhantomData<fn(&T)>,
}

impl<T: Serialize + DeserializeOwned> JsonlLog<T> {
    /// Opens the log at `path` for appending (created if missing) and returns it with
    /// the records already there; a torn last line is cut away first.
    ///
    /// # Errors
    /// As [`read_records`]; the file cannot be truncated or opened.
    pub fn open(path: &Path) -> Result<(Self, Vec<T>)> {
        let records = read_records(path, true)?;
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {} for appending", path.display()))?;
        Ok((Self { path: path.to_owned(), file: Mutex::new(file), record: PhantomData }, records))
    }

    /// Appends one record as one line, in one write.
    ///
    /// # Errors
    /// The record cannot be serialised, or the write fails; the error names the file.
    pub fn append(&self, record: &T) -> Result<()> {
        let mut line = serde_json::to_string(record).with_context(|| format!("cannot serialise a record of {}", self.path.display()))?;
        line.push('\n');
        let mut f = self.file.lock().map_err(|_| anyhow!("{}: a writer panicked", self.path.display()))?;
        f.write_all(line.as_bytes()).with_context(|| format!("cannot append to {}", self.path.display()))?;
        f.flush().with_context(|| format!("cannot append to {}", self.path.display()))?;
        Ok(())
    }

    /// The log's file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
    struct Rec {
        id: usize,
        text: String,
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("jsonl_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_torn_last_line_is_dropped_and_truncated() {
        let dir = scratch("torn");
        let path = dir.join("log.jsonl");
        let rec = Rec { id: 0, text: "a record long enough to tear".into() };
        let line = serde_json::to_string(&rec).unwrap() + "\n";
        std::fs::write(&path, format!("{line}{}", &line[..20])).unwrap();
        assert_eq!(read_records::<Rec>(&path, false).unwrap(), vec![rec.clone()]);
        assert_eq!(std::fs::read_to_string(&path).unwrap().len(), line.len() + 20, "no repair without asking");
        assert_eq!(read_records::<Rec>(&path, true).unwrap(), vec![rec]);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), line);
        std::fs::write(&path, format!("{{not json\n{line}")).unwrap();
        assert!(read_records::<Rec>(&path, true).unwrap_err().to_string().contains("line 1"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn opening_cuts_a_torn_line_keeps_the_records_and_appends_on_a_fresh_line() {
        let dir = scratch("open");
        let path = dir.join("log.jsonl");
        let recs: Vec<Rec> = (0..3).map(|id| Rec { id, text: format!("record {id}") }).collect();
        let (log, existing) = JsonlLog::<Rec>::open(&path).unwrap();
        assert!(existing.is_empty() && path.is_file(), "a missing log is created empty");
        for r in &recs[..2] {
            log.append(r).unwrap();
        }
        drop(log);
        // Killed mid-write: half of the third record, no newline.
        let third = serde_json::to_string(&recs[2]).unwrap();
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(&third.as_bytes()[..third.len() / 2]).unwrap();
        drop(f);
        let (log, existing) = JsonlLog::<Rec>::open(&path).unwrap();
        assert_eq!(existing, recs[..2]);
        log.append(&recs[2]).unwrap();
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        let want: String = recs.iter().map(|r| serde_json::to_string(r).unwrap() + "\n").collect();
        assert_eq!(text, want, "every record once, whole lines only");
        let (_, all) = JsonlLog::<Rec>::open(&path).unwrap();
        assert_eq!(all, recs);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
