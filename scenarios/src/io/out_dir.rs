//! Output folders that are never half-written, never mixed and never shared by two
//! running commands.
//!
//! - **Kind.** Every output folder holds a marker, [`MARKER`], naming the command that
//!   wrote it. A folder that holds another command's output (recognised by the marker,
//!   or by its files for folders written before markers existed), files that are no
//!   harvest-twin output at all, or the command's own input is refused unless the user
//!   passes `--force`.
//! - **Lock.** A command holds an advisory lock (`flock` through [`std::fs::File::try_lock`])
//!   on a lock file for as long as it writes; a second command on the same folder is
//!   refused with the first one's pid and command line. The kernel releases the lock
//!   when a process dies, so a killed command never leaves a stale lock.
//! - **Staged** commands (`render`, `run`, `perceive`, `calibrate`, `sweep-merge`)
//!   write into a hidden sibling `.NAME.partial` and [`Staged::commit`] renames it into
//!   place when they succeed: a failed or killed command leaves the previous complete
//!   output untouched. The lock file is the sibling `.NAME.lock`.
//! - **Resumable** commands (`sweep`, `dataset`) keep writing into the folder itself
//!   (their logs are appended a record at a time, so a killed command loses at most the
//!   record in progress) and lock `NAME/.lock` (a dataset shard `NAME/.lock.shardKofN`,
//!   so that the shards of one dataset can share a folder).

use std::io::{Read as _, Write as _};
use std::path::{Component, Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The marker file in every output folder: `{"kind": "render", "version": "0.1.0"}`.
pub const MARKER: &str = ".harvest-twin-output.json";

/// The command whose output a folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `harvest-twin render`.
    Render,
    /// `harvest-twin run`.
    Run,
    /// `harvest-twin perceive`.
    Perceive,
    /// `harvest-twin calibrate`.
    Calibrate,
    /// `harvest-twin dataset`.
    Dataset,
    /// `harvest-twin sweep`.
    Sweep,
    /// `harvest-twin sweep-merge`.
    SweepMerge,
    /// `harvest-twin tune`.
    Tune,
}

impl Kind {
    /// The subcommand's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Kind::Render => "render",
            Kind::Run => "run",
            Kind::Perceive => "perceive",
            Kind::Calibrate => "calibrate",
            Kind::Dataset => "dataset",
            Kind::Sweep => "sweep",
            Kind::SweepMerge => "sweep-merge",
            Kind::Tune => "tune",
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        [Kind::Render, Kind::Run, Kind::Perceive, Kind::Calibrate, Kind::Dataset, Kind::Sweep, Kind::SweepMerge, Kind::Tune]
            .into_iter()
            .find(|k| k.name() == s)
    }

    /// Recognises a folder written before markers existed by its files.
    fn by_files(dir: &Path) -> Option<Self> {
        let has = |p: &str| dir.join(p).exists();
        if has("sweep.json") || has("runs.jsonl") {
            Some(Kind::Sweep)
        } else if has("coco") || has("manifest.jsonl") {
            Some(Kind::Dataset)
        } else if has("events.jsonl") {
            Some(Kind::Run)
        } else if has("frames") && has("ground_truth.json") {
            Some(Kind::Render)
        } else if has("tune.json") {
            Some(Kind::Tune)
        } else if has("tracks.json") {
            Some(Kind::Perceive)
        } else if has("calibration.toml") && has("report.json") {
            Some(Kind::Calibrate)
        } else {
            None
        }
    }
}

/// What an existing folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Holds {
    /// Nothing (missing, or empty but for hidden lock and partial files).
    Nothing,
    /// A command's output.
    Output(Kind),
    /// Files that are no harvest-twin output.
    Foreign,
}

fn holds(dir: &Path) -> Result<Holds> {
    if !dir.exists() {
        return Ok(Holds::Nothing);
    }
    if !dir.is_dir() {
        bail!("--out {} is a file, not a folder", dir.display());
    }
    let marker = dir.join(MARKER);
    if marker.exists() {
        let text = std::fs::read_to_string(&marker).with_context(|| format!("cannot read {}", marker.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("cannot parse {}", marker.display()))?;
        let name = v.get("kind").and_then(serde_json::Value::as_str).unwrap_or("");
        return Kind::from_name(name).map(Holds::Output).with_context(|| format!("{}: unknown output kind `{name}`", marker.display()));
    }
    if let Some(k) = Kind::by_files(dir) {
        return Ok(Holds::Output(k));
    }
    let mut entries = std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    let visible = entries.any(|e| e.is_ok_and(|e| !e.file_name().to_string_lossy().starts_with(".lock")));
    Ok(if visible { Holds::Foreign } else { Holds::Nothing })
}

/// `p` made absolute and free of `.` and `..` (lexically; the path need not exist).
fn absolute(p: &Path) -> PathBuf {
    let p = std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
    let p = p.canonicalize().unwrap_or(p);
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// Refuses a folder that holds another kind of output, foreign files or one of the
/// command's inputs, unless `force`.
fn check_folder(out: &Path, kind: Kind, inputs: &[&Path], force: bool) -> Result<Holds> {
    let held = holds(out)?;
    if force {
        return Ok(held);
    }
    let out_abs = absolute(out);
    for input in inputs {
        let inp = absolute(input);
        if inp.starts_with(&out_abs) {
            bail!(
                "--out {} holds this command's input {}: write the output elsewhere, or pass --force to replace the folder",
                out.display(),
                input.display()
            );
        }
    }
    match held {
        Holds::Output(k) if k != kind && !(kind == Kind::SweepMerge && k == Kind::Sweep) => bail!(
            "--out {} holds the output of `harvest-twin {}`, not `{}`: use another folder, or pass --force to replace it",
            out.display(),
            k.name(),
            kind.name()
        ),
        Holds::Foreign => bail!(
            "--out {} is not empty and holds no harvest-twin output: use another folder, or pass --force to replace it",
            out.display()
        ),
        _ => Ok(held),
    }
}

/// An advisory lock held for as long as the value lives.
#[derive(Debug)]
pub struct Lock {
    _file: std::fs::File,
}

impl Lock {
    /// Takes the lock on `path` (created if missing), or says who holds it.
    ///
    /// # Errors
    /// The lock file cannot be opened, or another process holds the lock (the message
    /// names it and `what` it guards).
    pub fn take(path: &Path, what: &Path) -> Result<Self> {
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                bail!(
                    "{} is in use by another running harvest-twin command ({}); wait for it to finish, or use another --out",
                    what.display(),
                    if holder.is_empty() { "unknown process" } else { holder }
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("cannot lock {}", path.display()));
            }
        }
        let args: Vec<String> = std::env::args().collect();
        file.set_len(0).and_then(|()| write!(file, "pid {}: {}", std::process::id(), args.join(" ")).and_then(|()| file.flush())).ok();
        Ok(Self { _file: file })
    }
}

fn write_marker(dir: &Path, kind: Kind) -> Result<()> {
    let text = serde_json::json!({"kind": kind.name(), "version": env!("CARGO_PKG_VERSION")}).to_string() + "\n";
    crate::io::write_atomic(&dir.join(MARKER), text.as_bytes())
}

/// The parent folder and the file name of `out` (`.` for a bare name).
fn split(out: &Path) -> Result<(PathBuf, String)> {
    let name = out.file_name().with_context(|| format!("--out {} names no folder", out.display()))?.to_string_lossy().into_owned();
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    Ok((parent, name))
}

/// An output folder written aside and renamed into place by [`Staged::commit`]; dropped
/// without a commit, the partial folder is removed and the previous output stays.
#[derive(Debug)]
pub struct Staged {
    out: PathBuf,
    work: PathBuf,
    old: PathBuf,
    committed: bool,
    _lock: Lock,
}

impl Staged {
    /// Claims `out` for `kind`: checks what it holds against `inputs` and `force`, takes
    /// the lock and creates the empty partial folder.
    ///
    /// # Errors
    /// A refused folder, a folder in use, or a folder that cannot be created.
    pub fn begin(out: &Path, kind: Kind, inputs: &[&Path], force: bool) -> Result<Self> {
        let (parent, name) = split(out)?;
        std::fs::create_dir_all(&parent).with_context(|| format!("cannot create {}", parent.display()))?;
        let lock = Lock::take(&parent.join(format!(".{name}.lock")), out)?;
        let work = parent.join(format!(".{name}.partial"));
        let old = parent.join(format!(".{name}.old"));
        // A command killed between its two renames leaves the previous output aside.
        if !out.exists() && old.is_dir() {
            std::fs::rename(&old, out).with_context(|| format!("cannot restore {} to {}", old.display(), out.display()))?;
        }
        check_folder(out, kind, inputs, force)?;
        for stale in [&work, &old] {
            if stale.exists() {
                std::fs::remove_dir_all(stale).with_context(|| format!("cannot remove the stale {}", stale.display()))?;
            }
        }
        std::fs::create_dir_all(&work).with_context(|| format!("cannot create {}", work.display()))?;
        write_marker(&work, kind)?;
        Ok(Self { out: out.to_owned(), work, old, committed: false, _lock: lock })
    }

    /// Where the command writes until it commits.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.work
    }

    /// `path` inside the final folder mapped to the partial one (other paths as given).
    #[must_use]
    pub fn map(&self, path: &Path) -> PathBuf {
        let (p, o) = (absolute(path), absolute(&self.out));
        match p.strip_prefix(&o) {
            Ok(rel) => self.work.join(rel),
            Err(_) => path.to_owned(),
        }
    }

    /// Moves the finished output into place, replacing the previous one.
    ///
    /// # Errors
    /// A rename or removal fails; the error names the folders.
    pub fn commit(mut self) -> Result<()> {
        if self.out.exists() {
            std::fs::rename(&self.out, &self.old)
                .with_context(|| format!("cannot move the previous {} aside to {}", self.out.display(), self.old.display()))?;
        }
        std::fs::rename(&self.work, &self.out)
            .with_context(|| format!("cannot rename {} to {}", self.work.display(), self.out.display()))?;
        self.committed = true;
        if self.old.exists() {
            std::fs::remove_dir_all(&self.old).with_context(|| format!("cannot remove the previous output {}", self.old.display()))?;
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.work);
        }
    }
}

/// A resumable command's output folder, written in place under its lock.
#[derive(Debug)]
pub struct InPlace {
    _lock: Lock,
}

impl InPlace {
    /// Claims `out` for `kind`: checks what it holds (with `force`, a folder of another
    /// kind is emptied first), creates it, writes the marker and takes `out/lock_name`.
    ///
    /// # Errors
    /// A refused folder, a folder in use, or a folder that cannot be created.
    pub fn open(out: &Path, kind: Kind, lock_name: &str, inputs: &[&Path], force: bool) -> Result<Self> {
        let held = check_folder(out, kind, inputs, force)?;
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        let lock = Lock::take(&out.join(lock_name), out)?;
        if force && held != Holds::Nothing && held != Holds::Output(kind) {
            clear(out)?;
        }
        write_marker(out, kind)?;
        Ok(Self { _lock: lock })
    }
}

/// Empties a resumable output folder of another configuration (`--force`) and marks it
/// as `kind`'s again; the lock files stay.
///
/// # Errors
/// An entry cannot be removed, or the marker cannot be written.
pub fn start_over(dir: &Path, kind: Kind) -> Result<()> {
    clear(dir)?;
    write_marker(dir, kind)
}

/// Removes everything in `dir` but the lock files (`.lock*`).
fn clear(dir: &Path) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let e = e.with_context(|| format!("cannot list {}", dir.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(".lock") {
            continue;
        }
        let p = e.path();
        let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        r.with_context(|| format!("cannot remove {}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("harvest-twin-outdir-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A committed output replaces the previous one whole; a dropped one leaves it
    /// byte-identical and no partial folder behind.
    #[test]
    fn commit_replaces_and_drop_keeps_the_previous_output() {
        let root = tmp("commit");
        let out = root.join("o");
        let s = Staged::begin(&out, Kind::Render, &[], false).unwrap();
        std::fs::write(s.dir().join("a.txt"), "first").unwrap();
        std::fs::write(s.dir().join("stale.txt"), "only in the first").unwrap();
        s.commit().unwrap();
        let s = Staged::begin(&out, Kind::Render, &[], false).unwrap();
        std::fs::write(s.dir().join("a.txt"), "second, failed").unwrap();
        drop(s);
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "first");
        assert!(!root.join(".o.partial").exists());
        let s = Staged::begin(&out, Kind::Render, &[], false).unwrap();
        std::fs::write(s.dir().join("a.txt"), "third").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "third");
        assert!(!out.join("stale.txt").exists(), "a file of the previous output survived");
        assert!(!root.join(".o.old").exists());
    }

    /// Another kind, foreign files and the command's own input are refused; --force
    /// lets them through.
    #[test]
    fn other_kinds_foreign_files_and_inputs_are_refused() {
        let root = tmp("kinds");
        let out = root.join("o");
        Staged::begin(&out, Kind::Render, &[], false).unwrap().commit().unwrap();
        let e = Staged::begin(&out, Kind::Run, &[], false).unwrap_err().to_string();
        assert!(e.contains("holds the output of `harvest-twin render`, not `run`") && e.contains("--force"), "{e}");
        assert!(Staged::begin(&out, Kind::Run, &[], true).is_ok());
        let foreign = root.join("f");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("thesis.pdf"), "x").unwrap();
        let e = Staged::begin(&foreign, Kind::Run, &[], false).unwrap_err().to_string();
        assert!(e.contains("holds no harvest-twin output"), "{e}");
        let prior = out.join("calibration.toml");
        std::fs::write(&prior, "x").unwrap();
        let e = Staged::begin(&out, Kind::Render, &[&prior], false).unwrap_err().to_string();
        assert!(e.contains("holds this command's input"), "{e}");
        // A legacy folder (no marker) is recognised by its files.
        let legacy = root.join("legacy");
        std::fs::create_dir_all(&legacy).unwrap();
        std::fs::write(legacy.join("events.jsonl"), "").unwrap();
        let e = InPlace::open(&legacy, Kind::Sweep, ".lock", &[], false).unwrap_err().to_string();
        assert!(e.contains("`harvest-twin run`, not `sweep`"), "{e}");
    }

    /// A second claim while the first is held is refused with the holder's pid.
    #[test]
    fn a_folder_in_use_is_refused() {
        let root = tmp("lock");
        let out = root.join("o");
        let first = Staged::begin(&out, Kind::Render, &[], false).unwrap();
        let e = Staged::begin(&out, Kind::Render, &[], false).unwrap_err().to_string();
        assert!(e.contains("in use by another running harvest-twin command") && e.contains(&format!("pid {}", std::process::id())), "{e}");
        drop(first);
        assert!(Staged::begin(&out, Kind::Render, &[], false).is_ok());
        let d = root.join("d");
        let a = InPlace::open(&d, Kind::Dataset, ".lock.shard0of2", &[], false).unwrap();
        assert!(InPlace::open(&d, Kind::Dataset, ".lock.shard1of2", &[], false).is_ok(), "two shards of one dataset share a folder");
        assert!(InPlace::open(&d, Kind::Dataset, ".lock.shard0of2", &[], false).is_err());
        drop(a);
    }

    /// A command killed between moving the previous output aside and renaming the new
    /// one into place: the next claim restores the previous output first.
    #[test]
    fn an_interrupted_commit_is_recovered() {
        let root = tmp("recover");
        let out = root.join("o");
        let s = Staged::begin(&out, Kind::Run, &[], false).unwrap();
        std::fs::write(s.dir().join("report.json"), "good").unwrap();
        s.commit().unwrap();
        std::fs::rename(&out, root.join(".o.old")).unwrap();
        let s = Staged::begin(&out, Kind::Run, &[], false).unwrap();
        assert_eq!(std::fs::read_to_string(out.join("report.json")).unwrap(), "good");
        drop(s);
    }
}
