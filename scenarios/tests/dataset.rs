//! Synthetic datasets: COCO read back by pycocotools against the id images and the
//! ground truth, determinism, resumption (also after a torn manifest line), sharding,
//! randomisation spread, bad ranges.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};

use scenarios::dataset::{DatasetConfig, DatasetRun, draw, run, sample_seed};

fn small_config(samples: usize) -> DatasetConfig {
    let mut cfg = DatasetConfig::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("dataset.toml")).unwrap();
    cfg.samples = samples;
    cfg.scene.cameras.width = 256;
    cfg.scene.cameras.height = 192;
    cfg
}

fn generate(cfg: &DatasetConfig, out: &Path, shard: (usize, usize), limit: Option<usize>) {
    run(&DatasetRun { config: cfg, out, shard, progress: false, limit, force: false }).unwrap();
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("harvest-twin-dataset-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if !p.file_name().unwrap().to_string_lossy().starts_with("manifest.shard") {
                out.push((p.strip_prefix(dir).unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn coco_reads_back_with_pycocotools_against_ids_and_ground_truth() {
    let out = tmp("coco");
    generate(&small_config(3), &out, (0, 1), None);
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/coco_check.py");
    // Three samples of three cameras: all nine images must be checked.
    let o = std::process::Command::new("python3")
        .arg(&script)
        .arg(&out)
        .arg("9")
        .output()
        .expect("python3 is needed for the COCO check (scripts/setup.sh installs it)");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("ModuleNotFoundError"), "pycocotools, numpy or pillow missing: run scripts/setup.sh\n{stderr}");
    assert!(o.status.success(), "COCO check failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains(" passed, 0 failed"), "{stdout}");
    assert!(stdout.contains("9 images,"), "{stdout}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn same_config_and_seed_give_the_same_bytes_and_resume_loses_nothing() {
    let cfg = small_config(4);
    let a = tmp("a");
    let b = tmp("b");
    generate(&cfg, &a, (0, 1), None);
    // Interrupted after two samples, then run again: the same dataset.
    generate(&cfg, &b, (0, 1), Some(2));
    let partial = std::fs::read_to_string(b.join("manifest.jsonl")).unwrap();
    assert_eq!(partial.lines().count(), 2);
    generate(&cfg, &b, (0, 1), None);
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.len(), fb.len());
    for ((na, da), (nb, db)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(da == db, "{na} differs between an uninterrupted and a resumed run");
    }
    // A third run finds everything finished and writes nothing new.
    let s = run(&DatasetRun { config: &cfg, out: &b, shard: (0, 1), progress: false, limit: None, force: false }).unwrap();
    assert_eq!((s.written, s.skipped), (0, 4));
    let _ = (std::fs::remove_dir_all(&a), std::fs::remove_dir_all(&b));
}

#[test]
fn a_manifest_line_torn_by_a_crash_is_cut_and_the_sample_redone_once() {
    let cfg = small_config(3);
    let out = tmp("torn");
    generate(&cfg, &out, (0, 1), Some(2));
    let manifest = out.join("manifest.jsonl");
    let whole = std::fs::read_to_string(&manifest).unwrap();
    let lines: Vec<&str> = whole.lines().collect();
    assert_eq!(lines.len(), 2);
    // Killed while appending sample 1's line: half of it on disk, no newline.
    std::fs::write(&manifest, format!("{}\n{}", lines[0], &lines[1][..lines[1].len() / 2])).unwrap();
    let resume = || run(&DatasetRun { config: &cfg, out: &out, shard: (0, 1), progress: false, limit: None, force: false }).unwrap();
    let s = resume();
    assert_eq!((s.written, s.skipped), (2, 1), "sample 1 is redone");
    // The next resume reads every line: a record appended onto the torn one would stop it.
    let s = resume();
    assert_eq!((s.written, s.skipped), (0, 3));
    let text = std::fs::read_to_string(&manifest).unwrap();
    assert!(text.ends_with('\n'), "{text}");
    let ids: Vec<u64> = text.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["id"].as_u64().unwrap()).collect();
    assert_eq!(ids, [0, 1, 2], "every sample exactly once");
    assert_eq!(text.lines().take(2).collect::<Vec<_>>(), lines, "the redone sample's line is the one that was torn");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn shards_together_equal_the_unsharded_dataset() {
    let cfg = small_config(3);
    let whole = tmp("whole");
    let sharded = tmp("sharded");
    generate(&cfg, &whole, (0, 1), None);
    generate(&cfg, &sharded, (0, 2), None);
    generate(&cfg, &sharded, (1, 2), None);
    let ann = |d: &Path| std::fs::read(d.join("coco/annotations.json")).unwrap();
    assert!(ann(&whole) == ann(&sharded), "merged shards' annotations differ from the unsharded run");
    let mut lines: Vec<String> = ["manifest.shard0of2.jsonl", "manifest.shard1of2.jsonl"]
        .iter()
        .flat_map(|f| std::fs::read_to_string(sharded.join(f)).unwrap().lines().map(str::to_owned).collect::<Vec<_>>())
        .collect();
    lines.sort();
    let mut want: Vec<String> = std::fs::read_to_string(whole.join("manifest.jsonl")).unwrap().lines().map(str::to_owned).collect();
    want.sort();
    assert_eq!(lines, want);
    let _ = (std::fs::remove_dir_all(&whole), std::fs::remove_dir_all(&sharded));
}

#[test]
fn randomisation_varies_what_it_claims() {
    let cfg = small_config(50);
    let draws: Vec<_> = (0..50).map(|i| draw(&cfg, sample_seed(cfg.seed, i))).collect();
    let r = &cfg.randomise;
    let spread = |range: Option<[f32; 2]>, f: &dyn Fn(&scenarios::dataset::SampleParams) -> f32, name: &str| {
        let [a, b] = range.unwrap();
        let v: Vec<f32> = draws.iter().map(f).collect();
        let (lo, hi) = v.iter().fold((f32::MAX, f32::MIN), |(l, h), &x| (l.min(x), h.max(x)));
        assert!(lo >= a - 1e-6 && hi <= b + 1e-6, "{name}: draws [{lo}, {hi}] outside [{a}, {b}]");
        // 50 uniform draws cover all but ~2/51 of the range on average; demand 70 %.
        assert!(hi - lo >= 0.7 * (b - a), "{name}: draws span [{lo}, {hi}] of [{a}, {b}]");
    };
    spread(r.led_intensity, &|p| p.led_intensity, "led_intensity");
    spread(r.colour_temperature_k, &|p| p.colour_temperature_k, "colour_temperature_k");
    spread(r.soil_albedo_scale, &|p| p.soil_albedo_scale, "soil_albedo_scale");
    spread(r.soil_moisture, &|p| p.soil_moisture, "soil_moisture");
    spread(r.soil_texture_variation, &|p| p.soil_texture_variation, "soil_texture_variation");
    spread(r.clods_per_m2, &|p| p.clods_per_m2, "clods_per_m2");
    spread(r.straw_per_m2, &|p| p.straw_per_m2, "straw_per_m2");
    spread(r.weeds_per_m2, &|p| p.weeds_per_m2, "weeds_per_m2");
    spread(r.spear_colour_scale, &|p| p.spear_colour_scale, "spear_colour_scale");
    spread(r.diameter_mean_m, &|p| p.diameter_mean_m, "diameter_mean_m");
    spread(r.tilt_sd_rad, &|p| p.tilt_sd_rad, "tilt_sd_rad");
    spread(r.curvature_max_per_m, &|p| p.curvature_max_per_m, "curvature_max_per_m");
    spread(r.exposure, &|p| p.exposure, "exposure");
    spread(r.gain_db, &|p| p.gain_db, "gain_db");
    spread(r.shot_noise, &|p| p.shot_noise, "shot_noise");
    spread(r.read_noise, &|p| p.read_noise, "read_noise");
    spread(r.blur_px, &|p| p.blur_px, "blur_px");
    spread(r.vignetting, &|p| p.vignetting, "vignetting");
    let tilt = r.rig_tilt_rad.unwrap();
    spread(Some([-tilt, tilt]), &|p| p.rig_pitch_rad, "rig_pitch_rad");
    spread(Some([-tilt, tilt]), &|p| p.rig_roll_rad, "rig_roll_rad");
    // Binomial(50, 0.1): P(0 events) = 0.5 %; a few of each must appear.
    let cover_off = draws.iter().filter(|p| p.lighting_mode == render::LightingMode::CoverOff).count();
    let failed = draws.iter().filter(|p| p.failed_light.is_some()).count();
    assert!((1..=15).contains(&cover_off), "{cover_off} cover-off samples of 50 at p = 0.1");
    assert!((1..=15).contains(&failed), "{failed} failed-light samples of 50 at p = 0.1");
    // The drawn values really reach the scene that is rendered.
    let sc = scenarios::dataset::sample_scenario(&cfg, &draws[0]);
    assert_eq!(sc.cameras.exposure, draws[0].exposure);
    assert_eq!(sc.bed.weeds.per_m2, draws[0].weeds_per_m2);
}

#[test]
fn invalid_ranges_are_named() {
    let mut cfg = small_config(2);
    cfg.randomise.soil_moisture = Some([0.8, 0.2]);
    let msg = cfg.validate().unwrap_err();
    assert!(msg.contains("randomise.soil_moisture") && msg.contains("min must be <= max"), "{msg}");
    let mut cfg = small_config(2);
    cfg.randomise.weeds_per_m2 = Some([-1.0, 3.0]);
    assert!(cfg.validate().unwrap_err().contains("randomise.weeds_per_m2"));
    let mut cfg = small_config(2);
    cfg.split.train = 0.5;
    assert!(cfg.validate().unwrap_err().contains("split"));
    let path = std::env::temp_dir().join(format!("bad-dataset-{}.toml", std::process::id()));
    std::fs::write(&path, "samples = 3\n[randomise]\nsoil_wetness = [0.0, 1.0]\n").unwrap();
    let msg = DatasetConfig::load(&path).unwrap_err().to_string();
    assert!(msg.contains("randomise.soil_wetness"), "{msg}");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn mcap_recordings_read_back_with_foxglove_schemas() {
    let mut cfg = small_config(2);
    cfg.formats.mcap = true;
    let out = tmp("mcap");
    generate(&cfg, &out, (0, 1), None);
    for index in 0..2u64 {
        let bytes = std::fs::read(out.join(format!("mcap/{index:06}.mcap"))).unwrap();
        let mut topics: std::collections::BTreeMap<String, (String, usize)> = std::collections::BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.log_time, index * 1_000_000_000, "log time of {}", m.channel.topic);
            assert_eq!(m.channel.message_encoding, "json");
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            if schema.name == "foxglove.CompressedImage" {
                use base64::Engine;
                let png = base64::engine::general_purpose::STANDARD.decode(v["data"].as_str().unwrap()).unwrap();
                let img = image::load_from_memory(&png).unwrap();
                assert_eq!((img.width(), img.height()), (256, 192));
            }
            if schema.name == "foxglove.FrameTransforms" {
                assert_eq!(v["transforms"].as_array().unwrap().len(), 4); // world->rig, rig->3 cameras
            }
            let e = topics.entry(m.channel.topic.clone()).or_insert((schema.name.clone(), 0));
            e.1 += 1;
        }
        let want = [
            ("/cam0/calibration", "foxglove.CameraCalibration"),
            ("/cam0/image", "foxglove.CompressedImage"),
            ("/cam1/calibration", "foxglove.CameraCalibration"),
            ("/cam1/image", "foxglove.CompressedImage"),
            ("/cam2/calibration", "foxglove.CameraCalibration"),
            ("/cam2/image", "foxglove.CompressedImage"),
            ("/ground_truth/spears", "foxglove.SceneUpdate"),
            ("/tf", "foxglove.FrameTransforms"),
        ];
        let got: Vec<(&str, &str, usize)> = topics.iter().map(|(t, (s, n))| (t.as_str(), s.as_str(), *n)).collect();
        assert_eq!(got, want.iter().map(|(t, s)| (*t, *s, 1)).collect::<Vec<_>>());
    }
    let _ = std::fs::remove_dir_all(&out);
}
