//! Output folders with the real binary: a run that fails, or is killed with SIGKILL,
//! over a good output leaves it byte-identical; a second command on a folder in use is
//! refused and the first one's output is complete and recorded once.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().unwrap()
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_harvest-twin"));
    c.env("XDG_RUNTIME_DIR", "/tmp");
    c
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_owned(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// A scenario of a `length_m` bed, oracle targets.
fn scenario(dir: &Path, length_m: f64) -> PathBuf {
    let p = dir.join(format!("s{length_m}.toml"));
    std::fs::write(&p, format!("[bed]\nlength_m = {length_m}\n")).unwrap();
    p
}

#[test]
fn a_failed_or_killed_run_leaves_the_previous_output_untouched() {
    let root = std::env::temp_dir().join(format!("out_folders_run_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let out = root.join("out");
    let short = scenario(&root, 1.5);
    let o = bin().args(["run", "--perception", "oracle", "--quiet", "--out"]).arg(&out).arg(&short).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let good = snapshot(&out);
    assert!(good.contains_key(Path::new("report.json")) && good.contains_key(Path::new(".harvest-twin-output.json")), "{:?}", good.keys());

    // Fails after the folder is claimed: the recording cannot be created.
    let o = bin()
        .args(["run", "--perception", "oracle", "--quiet", "--record", "/proc/no/such/dir/x.mcap", "--out"])
        .arg(&out)
        .arg(&short)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(snapshot(&out) == good, "a failed run changed the previous output");
    assert!(!root.join(".out.partial").exists(), "a failed run left its partial folder");

    // Killed mid-run (a 30 m bed takes seconds): the previous output stays whole.
    let long = scenario(&root, 30.0);
    let mut child = bin().args(["run", "--perception", "oracle", "--quiet", "--out"]).arg(&out).arg(&long).spawn().unwrap();
    let t = Instant::now();
    while !root.join(".out.partial").exists() && t.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the 30 m run finished before it was killed; lengthen the bed");
    assert!(snapshot(&out) == good, "a killed run changed the previous output");
    // The next run clears the stale partial folder and replaces the output whole.
    let o = bin().args(["run", "--perception", "oracle", "--quiet", "--seed", "2", "--out"]).arg(&out).arg(&short).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!root.join(".out.partial").exists());
    let next = snapshot(&out);
    assert_ne!(next.get(Path::new("report.json")), good.get(Path::new("report.json")), "seed 2 wrote the same report");
    assert_eq!(next.keys().collect::<Vec<_>>(), good.keys().collect::<Vec<_>>(), "the replaced output holds other files");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_second_sweep_on_a_folder_in_use_is_refused() {
    let root = std::env::temp_dir().join(format!("out_folders_sweep_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let sweep = root.join("w.toml");
    let base = repo().join("scenarios/default.toml");
    std::fs::write(
        &sweep,
        format!(
            "base = {:?}\nperception = \"oracle\"\nseeds = [1, 2]\n[set]\n\"bed.length_m\" = 3.0\n[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = [0.5, 1.0]\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    let out = root.join("out");
    let mut first = bin().args(["sweep", "--quiet", "--jobs", "1", "--out"]).arg(&out).arg(&sweep).spawn().unwrap();
    let t = Instant::now();
    while !out.join("sweep.json").exists() && t.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = bin().args(["sweep", "--quiet", "--jobs", "1", "--out"]).arg(&out).arg(&sweep).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let first_status = first.wait().unwrap();
    assert!(first_status.success());
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("in use by another running harvest-twin command") && stderr.contains("pid"), "{stderr}");
    let lines = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 4, "each of the 4 runs is recorded once:\n{lines}");
    let _ = std::fs::remove_dir_all(&root);
}

/// A `perceive` whose every frame fails leaves the previous output as it was (it used
/// to replace a good tracks.json with an empty one), and says each frame's error once.
#[test]
fn a_perceive_whose_every_frame_fails_keeps_the_previous_tracks() {
    let root = std::env::temp_dir().join(format!("out_folders_perceive_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    // Two frames of 32 x 24 px images against a calibration of 160 x 120 px cameras.
    let mut sc = scenarios::Scenario::load(&repo().join("scenarios/default.toml")).unwrap();
    (sc.cameras.width, sc.cameras.height) = (160, 120);
    sc.bed.length_m = 1.0;
    let bed = scenes::generate(&sc.bed, 1).unwrap();
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(root.join("calib.toml"), scenarios::io::calibration::calibration_toml(&sc, &bed).unwrap()).unwrap();
    for f in ["000000", "000001"] {
        for c in ["cam0", "cam1", "cam2"] {
            let p = root.join("images").join(f).join(format!("{c}.png"));
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            image::RgbImage::from_pixel(32, 24, image::Rgb([90, 80, 60])).save(&p).unwrap();
        }
    }
    let out = root.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join(".harvest-twin-output.json"), "{\"kind\": \"perceive\"}\n").unwrap();
    std::fs::write(out.join("tracks.json"), "{\"targets\": [\"a good earlier result\"]}\n").unwrap();
    let before = snapshot(&out);
    let o = bin()
        .args(["perceive", "--quiet", "--images"])
        .arg(root.join("images"))
        .arg("--calib")
        .arg(root.join("calib.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("none of the 2 frames") && stderr.contains("left as it was"), "{stderr}");
    assert_eq!(stderr.matches("frame 1:").count(), 1, "each failed frame is reported once:\n{stderr}");
    assert!(snapshot(&out) == before, "the previous tracks.json changed");
    let _ = std::fs::remove_dir_all(&root);
}

/// A shorter render into a longer one's folder leaves no stale frame of the first.
#[test]
fn a_shorter_render_leaves_no_stale_frames() {
    let root = std::env::temp_dir().join(format!("out_folders_render_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let sc = root.join("small.toml");
    std::fs::write(&sc, "[bed]\nlength_m = 1.5\n[cameras]\nwidth = 160\nheight = 120\n").unwrap();
    let out = root.join("out");
    for frames in ["3", "1"] {
        let o = bin().args(["render", "--quiet", "--frames", frames, "--out"]).arg(&out).arg(&sc).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let mut dirs: Vec<String> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    dirs.sort();
    assert_eq!(dirs, ["000000"], "frames of the first render survived");
    let _ = std::fs::remove_dir_all(&root);
}
