//! The Slurm scripts of `docs/cluster.md` (`scripts/slurm/`), run by the real scheduler on
//! a single-node cluster of this machine (`scripts/slurm-local.sh`).
//!
//! A sweep of 9 oracle runs is run unsharded, then submitted as a 3-task job array with
//! an `afterany` merge, exactly as the docs show: the merge must hold every run of the
//! plan once and equal the unsharded sweep (`runs.jsonl` record by record but for the
//! wall-clock times, `points.json` byte for byte). Then the array is submitted again into
//! another folder and shard 1 is cancelled (`scancel`) after its first run is recorded;
//! the merge reports the missing runs; shard 1 is resubmitted alone (`--array=1` with the
//! shard count in `HARVEST_TWIN_SHARD_COUNT`, as the docs say) and merged again, which
//! must again equal the unsharded sweep, with no run lost or recorded twice.
//!
//! Where Slurm is missing and cannot be installed (not root, or no apt-get), the cluster
//! test prints why and returns; the docs test always runs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const SHARDS: usize = 3;
/// Runs of the sweep: three speeds × three seeds.
const RUNS: usize = 9;
/// The longest wait for a job, s.
const JOB_TIMEOUT_S: u64 = 600;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn the_docs_show_the_scripts_that_the_cluster_test_runs() {
    let docs = std::fs::read_to_string(repo().join("docs/cluster.md")).unwrap();
    for name in ["sweep-array.sh", "sweep-merge.sh"] {
        let script = std::fs::read_to_string(repo().join("scripts/slurm").join(name)).unwrap();
        assert!(
            docs.contains(&format!("`scripts/slurm/{name}`:\n\n```sh\n{script}```")),
            "docs/cluster.md must show scripts/slurm/{name} verbatim, under the line `scripts/slurm/{name}`:"
        );
    }
}

/// A running single-node cluster; stopped (exactly the daemons it started) on drop, also
/// when the test fails.
struct Cluster {
    dir: PathBuf,
    port: u16,
}

impl Cluster {
    /// `None` (and the reason printed) where Slurm cannot be installed here.
    fn start(dir: &Path) -> Option<Self> {
        // Ports of this process's own, so that a cluster left by another run does not answer.
        let port = 20_000 + u16::try_from(std::process::id() % 10_000).unwrap() * 2;
        let c = Self { dir: dir.to_path_buf(), port };
        let o = c.local("start");
        if o.status.code() == Some(3) {
            eprintln!("skipped: Slurm cannot be installed and started here: {}", String::from_utf8_lossy(&o.stderr).trim());
            std::mem::forget(c);
            return None;
        }
        assert!(o.status.success(), "scripts/slurm-local.sh start failed: {}\n{}", text(&o), logs(&dir.join("log")));
        Some(c)
    }

    fn local(&self, what: &str) -> Output {
        Command::new(repo().join("scripts/slurm-local.sh"))
            .arg(what)
            .env("HARVEST_TWIN_SLURM_DIR", &self.dir)
            .env("HARVEST_TWIN_SLURM_PORT", self.port.to_string())
            .output()
            .unwrap()
    }

    /// A Slurm client command against this cluster; its standard output.
    fn slurm(&self, cmd: &str, args: &[&str], work: &Path) -> String {
        let bin = Path::new(env!("CARGO_BIN_EXE_harvest-twin")).parent().unwrap().to_path_buf();
        let path =
            std::env::join_paths(std::iter::once(bin).chain(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()))).unwrap();
        let o = Command::new(cmd)
            .args(args)
            .current_dir(work)
            .env("SLURM_CONF", self.dir.join("slurm.conf"))
            .env("PATH", path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{cmd} {args:?}: {}", text(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Submits with `sbatch --parsable`; the job id.
    fn submit(&self, args: &[&str], work: &Path) -> String {
        let mut all = vec!["--parsable"];
        all.extend_from_slice(args);
        self.slurm("sbatch", &all, work).trim().split(';').next().unwrap().to_owned()
    }

    /// Waits until none of `jobs` (comma-separated ids) is pending or running.
    fn wait(&self, jobs: &str, work: &Path) {
        let start = Instant::now();
        loop {
            if self.slurm("squeue", &["-h", "-j", jobs], work).trim().is_empty() {
                eprintln!("jobs {jobs} ended after {:.1} s", start.elapsed().as_secs_f64());
                return;
            }
            if start.elapsed() > Duration::from_secs(JOB_TIMEOUT_S) {
                let queue = self.slurm("squeue", &["-j", jobs], work);
                let _ = self.slurm("scancel", &[jobs], work);
                panic!("jobs {jobs} still queued after {JOB_TIMEOUT_S} s:\n{queue}\n{}", logs(&work.join("logs")));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let o = self.local("stop");
        if !o.status.success() {
            eprintln!("scripts/slurm-local.sh stop: {}", text(&o));
        }
    }
}

/// Every file of a folder, for failure messages.
fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        s.push_str(&format!("--- {}\n{}\n", e.path().display(), std::fs::read_to_string(e.path()).unwrap_or_default()));
    }
    s
}

fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path).unwrap_or_default().lines().map(str::to_owned).collect()
}

/// A `runs.jsonl` record without what depends on the wall clock.
fn without_wall_clock(line: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("wall_s").unwrap();
    o.get_mut("report").unwrap().as_object_mut().unwrap().remove("timing").unwrap();
    v
}

/// Submissions of the docs' two scripts.
struct Jobs<'a> {
    cluster: &'a Cluster,
    dir: &'a Path,
}

impl Jobs<'_> {
    /// `sbatch --array=RANGE sweep-array.sh sweep.toml OUT`, then the merge of OUT after
    /// it (`afterany`); the two job ids. The resources are this machine's, not the
    /// script's defaults; `export` adds a variable to the array's environment.
    fn array_and_merge(&self, range: &str, export: Option<&str>, out: &str, merge_no: &str) -> (String, String) {
        let array_script = repo().join("scripts/slurm/sweep-array.sh").display().to_string();
        let merge_script = repo().join("scripts/slurm/sweep-merge.sh").display().to_string();
        let suffix = if export.is_some() { "-again" } else { "" };
        let mut args = vec![
            format!("--array={range}"),
            format!("--output=logs/{out}-shard-%a{suffix}.log"),
            "--cpus-per-task=1".to_owned(),
            "--mem=1G".to_owned(),
            "--time=00:10:00".to_owned(),
        ];
        if let Some(e) = export {
            args.push(format!("--export=ALL,{e}"));
        }
        args.extend([array_script, "sweep.toml".to_owned(), out.to_owned()]);
        let array = self.cluster.submit(&args.iter().map(String::as_str).collect::<Vec<_>>(), self.dir);
        let merge = self.cluster.submit(
            &[&format!("--dependency=afterany:{array}"), &format!("--output=logs/{out}-merge-{merge_no}.log"), &merge_script, out],
            self.dir,
        );
        (array, merge)
    }

    fn merge_log(&self, out: &str, merge_no: &str) -> String {
        std::fs::read_to_string(self.dir.join(format!("logs/{out}-merge-{merge_no}.log"))).unwrap()
    }
}

/// OUT/all (the merge) holds every run of the plan once, equal to the unsharded sweep:
/// `runs.jsonl` record by record but for the wall-clock times (the unsharded log is in
/// the order the runs finished, the merge's in run order), `points.json` byte for byte.
fn assert_same_as_unsharded(dir: &Path, out: &str) {
    let by_key = |path: &Path| -> BTreeMap<String, serde_json::Value> {
        let records = lines(path);
        let map: BTreeMap<String, serde_json::Value> =
            records.iter().map(|l| without_wall_clock(l)).map(|v| (v["key"].as_str().unwrap().to_owned(), v)).collect();
        assert_eq!((records.len(), map.len()), (RUNS, RUNS), "{}: one record per run of the plan", path.display());
        map
    };
    let merged = by_key(&dir.join(out).join("all/runs.jsonl"));
    let unsharded = by_key(&dir.join("unsharded/runs.jsonl"));
    assert_eq!(merged.keys().collect::<Vec<_>>(), unsharded.keys().collect::<Vec<_>>());
    for (key, m) in &merged {
        assert!(*m == unsharded[key], "{out}: run {key}: the merged record differs from the unsharded one");
    }
    assert_eq!(
        std::fs::read(dir.join(out).join("all/points.json")).unwrap(),
        std::fs::read(dir.join("unsharded/points.json")).unwrap(),
        "{out}: points.json of the merged shards and of the unsharded sweep"
    );
}

#[test]
fn a_sweep_as_a_slurm_array_equals_the_unsharded_sweep_and_a_cancelled_shard_resumes_without_loss_or_duplicates() {
    let dir = std::env::temp_dir().join(format!("slurm_array_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("logs")).unwrap();
    let Some(cluster) = Cluster::start(&dir.join("cluster")) else { return };

    // Nine oracle runs of a 3 m bed (a second or two each), three per shard.
    let base = repo().join("scenarios/default.toml");
    std::fs::write(
        dir.join("sweep.toml"),
        format!(
            "name = \"slurm-test\"\nbase = {:?}\nperception = \"oracle\"\nseeds = {{ count = 3, first = 2 }}\n[set]\n\"bed.length_m\" = 3.0\n[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = [1.0, 1.5, 2.0]\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_harvest-twin"))
        .current_dir(&dir)
        .args(["sweep", "sweep.toml", "--out", "unsharded", "--jobs", "2", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));

    // The docs' submission, with this machine's resources instead of the script's defaults.
    let job = Jobs { cluster: &cluster, dir: &dir };
    // 1. The array and its afterany merge: every run once, equal to the unsharded sweep.
    let (array, merge) = job.array_and_merge("0-2", None, "out", "1");
    job.cluster.wait(&format!("{array},{merge}"), &dir);
    let merged = job.merge_log("out", "1");
    assert!(merged.contains(&format!("{RUNS} of {RUNS} runs recorded (0 missing, 0 duplicates dropped, 0 failed)")), "{merged}");
    assert_same_as_unsharded(&dir, "out");

    // 2. The same array again into another folder; shard 1 is cancelled once its first run
    // is recorded, while two are still to do.
    let (array, merge) = job.array_and_merge("0-2", None, "out2", "1");
    let shard1 = dir.join("out2/shard-1/runs.jsonl");
    let start = Instant::now();
    while lines(&shard1).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(JOB_TIMEOUT_S), "shard 1 recorded no run:\n{}", logs(&dir.join("logs")));
        std::thread::sleep(Duration::from_millis(20));
    }
    cluster.slurm("scancel", &[&format!("{array}_1")], &dir);
    cluster.wait(&format!("{array}_1"), &dir);
    let recorded = lines(&shard1).len();
    let per_shard = RUNS / SHARDS;
    assert!(
        (1..per_shard).contains(&recorded),
        "shard 1 had recorded {recorded} of its {per_shard} runs when cancelled: it must be cut mid-sweep"
    );
    // The afterany merge runs after the cancelled task too, and says what is missing.
    cluster.wait(&format!("{array},{merge}"), &dir);
    let missing = per_shard - recorded;
    let merged = job.merge_log("out2", "1");
    assert!(merged.contains(&format!("{} of {RUNS} runs recorded ({missing} missing, 0 duplicates dropped", RUNS - missing)), "{merged}");

    // Shard 1 resubmitted alone, with the shard count (docs/cluster.md), then merged again.
    let (again, merge) = job.array_and_merge("1", Some("HARVEST_TWIN_SHARD_COUNT=3"), "out2", "2");
    cluster.wait(&format!("{again},{merge}"), &dir);
    let resumed = std::fs::read_to_string(dir.join("logs/out2-shard-1-again.log")).unwrap();
    assert!(
        resumed
            .contains(&format!("{missing} runs done, {recorded} skipped (already recorded), 0 failed, of {per_shard} in shard 1/{SHARDS}")),
        "{resumed}"
    );
    assert_eq!(lines(&shard1).len(), per_shard, "shard 1 after the resubmission: each of its runs once");
    let merged = job.merge_log("out2", "2");
    assert!(merged.contains(&format!("{RUNS} of {RUNS} runs recorded (0 missing, 0 duplicates dropped, 0 failed)")), "{merged}");
    assert_same_as_unsharded(&dir, "out2");
    drop(cluster);
    std::fs::remove_dir_all(&dir).unwrap();
}
