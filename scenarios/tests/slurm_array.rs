//! The Slurm scripts of `docs/cluster.md` (`scripts/slurm/`), run by the real scheduler on
//! a single-node cluster of this machine (`scripts/slurm-local.sh`).
//!
//! A sweep of 9 oracle runs is submitted as a 3-task job array with an `afterany` merge,
//! exactly as the docs show. While it runs, shard 1 is cancelled (`scancel`) after its
//! first run is recorded; the merge then reports the missing runs. Shard 1 is resubmitted
//! alone (`--array=1` with the shard count in `HARVEST_TWIN_SHARD_COUNT`, as the docs say)
//! with a second merge. The final merge must hold every run of the plan once and equal
//! the same sweep run unsharded: `runs.jsonl` record by record but for the wall-clock
//! times, `points.json` byte for byte.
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

#[test]
fn a_sweep_as_a_slurm_array_equals_the_unsharded_sweep_and_a_cancelled_shard_resumes() {
    let dir = std::env::temp_dir().join(format!("slurm_array_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("logs")).unwrap();
    let Some(cluster) = Cluster::start(&dir.join("cluster")) else { return };

    // Nine oracle runs of a 4 m bed (about a second or two each), three per shard.
    let base = repo().join("scenarios/default.toml");
    std::fs::write(
        dir.join("sweep.toml"),
        format!(
            "name = \"slurm-test\"\nbase = {:?}\nperception = \"oracle\"\nseeds = {{ count = 3, first = 2 }}\n[set]\n\"bed.length_m\" = 4.0\n[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = [1.0, 1.5, 2.0]\n",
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
    let array_script = repo().join("scripts/slurm/sweep-array.sh").display().to_string();
    let merge_script = repo().join("scripts/slurm/sweep-merge.sh").display().to_string();
    let resources = ["--cpus-per-task=1", "--mem=1G", "--time=00:10:00"];
    let mut args: Vec<&str> = vec!["--array=0-2", "--output=logs/shard-%a.log"];
    args.extend_from_slice(&resources);
    args.extend_from_slice(&[&array_script, "sweep.toml", "out"]);
    let array = cluster.submit(&args, &dir);
    let after = format!("--dependency=afterany:{array}");
    let merge = cluster.submit(&[&after, "--output=logs/merge-1.log", &merge_script, "out"], &dir);

    // Cancel shard 1 once its first run is recorded, while two are still to do.
    let shard1 = dir.join("out/shard-1/runs.jsonl");
    let start = Instant::now();
    while lines(&shard1).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(JOB_TIMEOUT_S), "shard 1 recorded no run:\n{}", logs(&dir.join("logs")));
        std::thread::sleep(Duration::from_millis(20));
    }
    cluster.slurm("scancel", &[&format!("{array}_1")], &dir);
    cluster.wait(&format!("{array}_1"), &dir);
    let recorded = lines(&shard1).len();
    assert!(
        (1..RUNS / SHARDS).contains(&recorded),
        "shard 1 had recorded {recorded} of its {} runs when cancelled: it must be cut mid-sweep",
        RUNS / SHARDS
    );

    // The afterany merge runs after the cancelled task too, and says what is missing.
    cluster.wait(&format!("{array},{merge}"), &dir);
    let missing = RUNS / SHARDS - recorded;
    let first_merge = std::fs::read_to_string(dir.join("logs/merge-1.log")).unwrap();
    assert!(first_merge.contains(&format!("{} of {RUNS} runs recorded ({missing} missing", RUNS - missing)), "{first_merge}");

    // Resubmit shard 1 alone, then merge again.
    let again = cluster.submit(
        &[
            "--array=1",
            "--export=ALL,HARVEST_TWIN_SHARD_COUNT=3",
            "--output=logs/resubmitted-%a.log",
            resources[0],
            resources[1],
            resources[2],
            &array_script,
            "sweep.toml",
            "out",
        ],
        &dir,
    );
    let after = format!("--dependency=afterany:{again}");
    let merge = cluster.submit(&[&after, "--output=logs/merge-2.log", &merge_script, "out"], &dir);
    cluster.wait(&format!("{again},{merge}"), &dir);
    let resumed = std::fs::read_to_string(dir.join("logs/resubmitted-1.log")).unwrap();
    assert!(
        resumed.contains(&format!("{missing} runs done, {recorded} skipped (already recorded), 0 failed, of 3 in shard 1/3")),
        "{resumed}"
    );
    assert_eq!(lines(&shard1).len(), RUNS / SHARDS, "shard 1 after the resubmission");
    let final_merge = std::fs::read_to_string(dir.join("logs/merge-2.log")).unwrap();
    assert!(final_merge.contains(&format!("{RUNS} of {RUNS} runs recorded (0 missing, 0 duplicates dropped, 0 failed)")), "{final_merge}");

    // Every run once, equal to the unsharded sweep (whose log is in the order the runs
    // finished; the merge's is in run order).
    let by_key = |path: &Path| -> BTreeMap<String, serde_json::Value> {
        let records = lines(path);
        let map: BTreeMap<String, serde_json::Value> =
            records.iter().map(|l| without_wall_clock(l)).map(|v| (v["key"].as_str().unwrap().to_owned(), v)).collect();
        assert_eq!((records.len(), map.len()), (RUNS, RUNS), "{}: one record per run of the plan", path.display());
        map
    };
    let merged = by_key(&dir.join("out/all/runs.jsonl"));
    let unsharded = by_key(&dir.join("unsharded/runs.jsonl"));
    assert_eq!(merged.keys().collect::<Vec<_>>(), unsharded.keys().collect::<Vec<_>>());
    for (key, m) in &merged {
        assert!(*m == unsharded[key], "run {key}: the merged record differs from the unsharded one");
    }
    assert_eq!(
        std::fs::read(dir.join("out/all/points.json")).unwrap(),
        std::fs::read(dir.join("unsharded/points.json")).unwrap(),
        "points.json of the merged shards and of the unsharded sweep"
    );
    drop(cluster);
    std::fs::remove_dir_all(&dir).unwrap();
}
