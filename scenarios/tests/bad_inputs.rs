//! Bad input across every subcommand, as a user would type it: each case writes its
//! files, runs the `harvest-twin` binary and requires a failure exit, no panic, and a
//! message naming the file, the key (or flag) and the bound. Every case fails before
//! any rendering or simulation starts, so the table runs in seconds.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().unwrap()
}

/// One bad input: the files it writes into its own folder (relative path, content),
/// its arguments (`{d}` is the case's folder, `{repo}` the repository), and the
/// fragments its error message must contain.
struct Case {
    name: &'static str,
    files: Vec<(&'static str, String)>,
    args: &'static str,
    expect: &'static [&'static str],
}

fn case(name: &'static str, files: Vec<(&'static str, String)>, args: &'static str, expect: &'static [&'static str]) -> Case {
    Case { name, files, args, expect }
}

/// A scenario file of one TOML snippet, run with `run --perception oracle`.
fn scenario(name: &'static str, toml: &str, expect: &'static [&'static str]) -> Case {
    case(name, vec![("s.toml", toml.to_owned())], "run {d}/s.toml --perception oracle --quiet --out {d}/out", expect)
}

/// A scenario file rendered with `render`.
fn render(name: &'static str, toml: &str, args: &'static str, expect: &'static [&'static str]) -> Case {
    case(name, vec![("s.toml", toml.to_owned())], args, expect)
}

/// A dataset configuration of one TOML snippet.
fn dataset(name: &'static str, toml: &str, expect: &'static [&'static str]) -> Case {
    case(name, vec![("d.toml", toml.to_owned())], "dataset {d}/d.toml --quiet --out {d}/out", expect)
}

/// A sweep file over the default scenario, oracle perception, 1.5 m beds.
fn sweep(name: &'static str, body: &str, expect: &'static [&'static str]) -> Case {
    let text = format!("base = \"{}/scenarios/default.toml\"\nperception = \"oracle\"\n{body}", repo().display());
    case(name, vec![("w.toml", text)], "sweep {d}/w.toml --quiet --jobs 1 --out {d}/out", expect)
}

/// A tiny three-camera frame folder (`images/000000/camN.png`, 32 x 24 px).
fn frames() -> Vec<(&'static str, String)> {
    vec![("images/000000/cam0.png", "png".into()), ("images/000000/cam1.png", "png".into()), ("images/000000/cam2.png", "png".into())]
}

/// The default scenario's true calibration TOML (1024 x 768), with `edit` applied to its text.
fn calibration(edit: impl Fn(String) -> String) -> String {
    let sc = scenarios::Scenario::load(&repo().join("scenarios/default.toml")).unwrap();
    let mut small = sc.clone();
    small.bed.length_m = 1.0;
    let bed = scenes::generate(&small.bed, 1).unwrap();
    edit(scenarios::io::calibration::calibration_toml(&sc, &bed).unwrap())
}

/// `perceive` on the tiny frames with a calibration and optional config.
fn perceive(name: &'static str, calib: String, config: Option<&str>, expect: &'static [&'static str]) -> Case {
    let mut files = frames();
    files.push(("calib.toml", calib));
    match config {
        Some(c) => {
            files.push(("pipeline.toml", c.to_owned()));
            case(
                name,
                files,
                "perceive --images {d}/images --calib {d}/calib.toml --config {d}/pipeline.toml --quiet --out {d}/out",
                expect,
            )
        }
        None => case(name, files, "perceive --images {d}/images --calib {d}/calib.toml --quiet --out {d}/out", expect),
    }
}

fn cases() -> Vec<Case> {
    let mut v = vec![
        // Scenario files: physics, densities, durations, thresholds, start, gates.
        scenario("length unit negative", "[physics]\nlength_unit_m = -1.0\n", &["s.toml", "physics.length_unit_m", "-1"]),
        scenario("length unit nan", "[physics]\nlength_unit_m = nan\n", &["s.toml", "physics.length_unit_m", "NaN"]),
        scenario("rate 0", "[physics]\nrate_hz = 0\n", &["s.toml", "physics.rate_hz", "100"]),
        scenario("solver iterations 0", "[physics]\nsolver_iterations = 0\n", &["s.toml", "physics.solver_iterations"]),
        scenario("weeds 1e9", "[bed.weeds]\nper_m2 = 1e9\n", &["s.toml", "bed.weeds.per_m2", "200"]),
        scenario("stubs 1e9", "[bed.weeds]\nstubs_per_m2 = 1e9\n", &["s.toml", "bed.weeds.stubs_per_m2", "500"]),
        scenario("clods 1e9", "[bed.soil]\nclods_per_m2 = 1e9\n", &["s.toml", "bed.soil.clods_per_m2", "2000"]),
        scenario("stones 1e9", "[bed.soil]\nstones_per_m2 = 1e9\n", &["s.toml", "bed.soil.stones_per_m2", "10000"]),
        scenario("straw 1e9", "[bed.soil]\nstraw_per_m2 = 1e9\n", &["s.toml", "bed.soil.straw_per_m2", "5000"]),
        scenario("crown spacing 1e-6", "[bed.spears]\ncrown_spacing_min_m = 1e-6\n", &["s.toml", "bed.spears.crown_spacing_min_m", "0.01"]),
        scenario(
            "crown spacing max huge",
            "[bed.spears]\ncrown_spacing_max_m = 1e6\n",
            &["s.toml", "bed.spears.crown_spacing_max_m", "10"],
        ),
        scenario(
            "bed too large for memory",
            "[bed]\nlength_m = 900.0\n",
            &["s.toml", "bed.length_m", "albedo texels", "GB", "the limit is 4.3 GB"],
        ),
        scenario(
            "fine grid on a long bed",
            "[bed]\nlength_m = 300.0\n[bed.soil]\ngrid_m = 0.002\n",
            &["s.toml", "bed.soil.grid_m", "limit"],
        ),
        scenario("grid too fine", "[bed.soil]\ngrid_m = 0.0001\n", &["s.toml", "bed.soil.grid_m", "0.002"]),
        scenario("bed length 0", "[bed]\nlength_m = 0.0\n", &["s.toml", "bed.length_m", "1000"]),
        scenario("bed length 1e4", "[bed]\nlength_m = 1e4\n", &["s.toml", "bed.length_m", "1000"]),
        scenario("bed width 5", "[bed]\nwidth_m = 5.0\n", &["s.toml", "bed.width_m", "1.4"]),
        scenario("apron negative", "[bed]\napron_m = -1.0\n", &["s.toml", "bed.apron_m", "10"]),
        scenario("ready fraction 2", "[bed.spears]\nready_fraction = 2.0\n", &["s.toml", "bed.spears.ready_fraction", "[0, 1]"]),
        scenario("tilt sd huge", "[bed.spears]\ntilt_sd_rad = 100.0\n", &["s.toml", "bed.spears.tilt_sd_rad", "1.6"]),
        scenario("relief scale huge", "[bed.soil]\nrelief_scale_m = 1e9\n", &["s.toml", "bed.soil.relief_scale_m", "100"]),
        scenario("duration 1e9", "[run]\nduration_s = 1e9\n", &["s.toml", "run.duration_s", "3600"]),
        scenario("duration negative", "[run]\nduration_s = -1.0\n", &["s.toml", "run.duration_s"]),
        scenario("camera rate 0", "[run]\ncamera_rate_hz = 0.0\n", &["s.toml", "run.camera_rate_hz", "1000"]),
        scenario("latency 20 s", "[run]\npipeline_latency_s = 20.0\n", &["s.toml", "run.pipeline_latency_s", "10"]),
        scenario("calibration window 0", "[run]\ncalibration_window = 0\n", &["s.toml", "run.calibration_window", "1000"]),
        scenario("calibration timesteps 100", "[run]\ncalibration_timesteps = 100\n", &["s.toml", "run.calibration_timesteps", "30"]),
        scenario("calibration error huge", "[run]\ncalibration_error_rad = 3.0\n", &["s.toml", "run.calibration_error_rad", "0.2"]),
        scenario("oracle latency -5", "[oracle]\nlatency_s = -5.0\n", &["s.toml", "oracle.latency_s", "10"]),
        scenario("oracle noise 1 m", "[oracle]\nposition_noise_m = 1.0\n", &["s.toml", "oracle.position_noise_m", "0.1"]),
        scenario(
            "threshold 7",
            "[pipeline.hypotheses]\nprobability_threshold = 7.0\n",
            &["s.toml", "pipeline.hypotheses.probability_threshold", "[0, 1]"],
        ),
        scenario(
            "threshold nan",
            "[pipeline.hypotheses]\nprobability_threshold = nan\n",
            &["s.toml", "pipeline.hypotheses.probability_threshold", "NaN"],
        ),
        scenario("ground grid 1 um", "[pipeline.ground]\nm_per_px = 1e-6\n", &["s.toml", "pipeline.ground.m_per_px", "0.0001"]),
        scenario("flow grid 0", "[pipeline.flow]\ngrid_cols = 0\n", &["s.toml", "pipeline.flow.grid_cols", "100"]),
        scenario("harvest window inverted", "[pipeline.decision]\nmax_height_m = 0.1\n", &["s.toml", "pipeline.decision.max_height_m"]),
        scenario("start 1e6", "[tractor]\nstart_x_m = 1e6\n", &["s.toml", "tractor.start_x_m", "bed.length_m"]),
        scenario("speed 0", "[tractor]\nspeed_m_per_s = 0.0\n", &["s.toml", "tractor.speed_m_per_s", "10"]),
        scenario("speed nan", "[tractor]\nspeed_m_per_s = nan\n", &["s.toml", "tractor.speed_m_per_s", "NaN"]),
        scenario(
            "vibration huge",
            "[tractor.vibration]\npitch_amplitude_rad = 5.0\n",
            &["s.toml", "tractor.vibration.pitch_amplitude_rad", "0.2"],
        ),
        scenario("camera width 100000", "[cameras]\nwidth = 100000\n", &["s.toml", "cameras.width", "8192"]),
        scenario("camera height 0", "[cameras]\nheight = 0\n", &["s.toml", "cameras.height", "16"]),
        scenario("exposure negative", "[cameras]\nexposure = -1.0\n", &["s.toml", "cameras.exposure", "1000"]),
        scenario("led 1e9", "[lighting]\nled_intensity = 1e9\n", &["s.toml", "lighting.led_intensity", "100"]),
        scenario("failed light 7", "[lighting]\nfailed_lights = [7]\n", &["s.toml", "lighting.failed_lights", "0-3"]),
        scenario("robot speed 0", "[robot.limits]\nmax_speed_m_per_s = 0.0\n", &["s.toml", "robot.limits.max_speed_m_per_s"]),
        scenario("gate nan", "[gate]\nsuccess_rate_min = nan\n", &["s.toml", "gate.success_rate_min"]),
        scenario("gate 1.01", "[gate]\nsuccess_rate_min = 1.01\n", &["s.toml", "gate.success_rate_min", "[0, 1]"]),
        scenario("unknown key", "[bed]\nlenght_m = 5.0\n", &["s.toml", "lenght_m"]),
        scenario("wrong type", "[bed]\nlength_m = \"five\"\n", &["s.toml", "bed.length_m"]),
        scenario("unknown section", "[bedd]\nlength_m = 5.0\n", &["s.toml", "bedd"]),
        scenario("malformed toml", "[bed\nlength_m = 5.0\n", &["s.toml"]),
        scenario("negative integer seed", "[run]\nseed = -1\n", &["s.toml", "run.seed"]),
        case("missing scenario", vec![], "run {d}/nothing.toml --perception oracle --out {d}/out", &["nothing.toml", "cannot read"]),
        // Flags.
        render("render frames 0", "", "render {d}/s.toml --frames 0 --quiet --out {d}/out", &["--frames 0", "ask for 1 to"]),
        render(
            "render frames 1e6",
            "",
            "render {d}/s.toml --frames 1000000 --quiet --out {d}/out",
            &["--frames 1000000", "frames", "ask for 1 to"],
        ),
        render(
            "render duration past the bed",
            "[run]\nduration_s = 600.0\n",
            "render {d}/s.toml --quiet --out {d}/out",
            &["run.duration_s", "ask for 1 to"],
        ),
        render("render frames not a number", "", "render {d}/s.toml --frames many --out {d}/out", &["--frames", "many"]),
        render("render seed negative", "", "render {d}/s.toml --seed -3 --out {d}/out", &["--seed"]),
        case(
            "run perception nonsense",
            vec![],
            "run {repo}/scenarios/default.toml --perception psychic --out {d}/out",
            &["--perception", "psychic"],
        ),
        case("run without out", vec![], "run {repo}/scenarios/default.toml", &["--out"]),
        case("sweep jobs 0", vec![], "sweep {repo}/sweeps/ci.toml --jobs 0 --out {d}/out", &["--jobs", "0"]),
        case("sweep jobs 100000", vec![], "sweep {repo}/sweeps/ci.toml --jobs 100000 --out {d}/out", &["--jobs", "100000"]),
        case("sweep shard 3/2", vec![], "sweep {repo}/sweeps/ci.toml --shard 3/2 --out {d}/out", &["--shard", "3/2"]),
        case("sweep shard garbage", vec![], "sweep {repo}/sweeps/ci.toml --shard x --out {d}/out", &["--shard", "x"]),
        case("sweep shard 0/0", vec![], "sweep {repo}/sweeps/ci.toml --shard 0/0 --out {d}/out", &["--shard"]),
        case("bench frames 0", vec![], "bench render {repo}/scenarios/default.toml --frames 0", &["--frames", "0"]),
        case("bench frames huge", vec![], "bench render {repo}/scenarios/default.toml --frames 99999999", &["--frames", "99999999"]),
        case(
            "bench resolution huge",
            vec![],
            "bench render {repo}/scenarios/default.toml --resolution 100000x10",
            &["--resolution", "8192"],
        ),
        case(
            "bench resolution garbage",
            vec![],
            "bench render {repo}/scenarios/default.toml --resolution big",
            &["--resolution", "WIDTHxHEIGHT"],
        ),
        case("unknown subcommand", vec![], "harvest --out {d}/out", &["harvest"]),
        case("unknown flag", vec![], "render {repo}/scenarios/default.toml --colour red --out {d}/out", &["--colour"]),
        case(
            "dataset samples u64 max",
            vec![],
            "dataset {repo}/scenarios/dataset.toml --samples 18446744073709551615 --out {d}/out",
            &["samples", "1000000", "TB"],
        ),
        case("dataset samples 0", vec![], "dataset {repo}/scenarios/dataset.toml --samples 0 --out {d}/out", &["samples", "1000000"]),
        case("dataset samples negative", vec![], "dataset {repo}/scenarios/dataset.toml --samples -1 --out {d}/out", &["--samples"]),
        // Dataset configurations.
        dataset("dataset weeds range 1e9", "[randomise]\nweeds_per_m2 = [0.0, 1e9]\n", &["d.toml", "randomise.weeds_per_m2", "200"]),
        dataset(
            "dataset range inverted",
            "[randomise]\nled_intensity = [2.0, 1.0]\n",
            &["d.toml", "randomise.led_intensity", "min must be <= max"],
        ),
        dataset("dataset range nan", "[randomise]\nexposure = [nan, 1.0]\n", &["d.toml", "randomise.exposure"]),
        dataset(
            "dataset probability 2",
            "[randomise]\none_light_failed_probability = 2.0\n",
            &["d.toml", "randomise.one_light_failed_probability", "[0, 1]"],
        ),
        dataset("dataset split", "[split]\ntrain = 0.5\nval = 0.1\ntest = 0.1\n", &["d.toml", "split", "summing to 1"]),
        dataset("dataset bed too short", "bed_length_m = 0.1\n", &["d.toml", "bed_length_m", "1.5"]),
        dataset("dataset samples 1e7", "samples = 10000000\n", &["d.toml", "samples", "1000000"]),
        dataset("dataset scene weeds 1e9", "[scene.bed.weeds]\nper_m2 = 1e9\n", &["d.toml", "bed.weeds.per_m2", "200"]),
        dataset("dataset unknown key", "[randomise]\nled = [0.5, 1.0]\n", &["d.toml", "led"]),
        dataset("dataset drift huge", "[randomise]\ncamera_drift_rad = 1.0\n", &["d.toml", "randomise.camera_drift_rad", "0.1"]),
        // Sweep files.
        sweep("sweep unknown key", "[[vary]]\nkey = \"bed.lenght_m\"\nvalues = [1.5]\n", &["w.toml", "bed.lenght_m"]),
        sweep(
            "sweep value out of range",
            "[[vary]]\nkey = \"physics.length_unit_m\"\nvalues = [-1.0]\n",
            &["w.toml", "physics.length_unit_m"],
        ),
        sweep("sweep weeds 1e9", "[set]\n\"bed.weeds.per_m2\" = 1e9\n", &["w.toml", "bed.weeds.per_m2", "200"]),
        sweep("sweep gate nan", "[gate]\nsuccess_rate_min = nan\n", &["w.toml", "success_rate_min"]),
        sweep("sweep no values", "[[vary]]\nkey = \"tractor.speed_m_per_s\"\nvalues = []\n", &["w.toml", "tractor.speed_m_per_s"]),
        sweep("sweep step 0", "[[vary]]\nkey = \"tractor.speed_m_per_s\"\nrange = [0.5, 1.0]\nstep = 0.0\n", &["w.toml", "step"]),
        case(
            "sweep base missing",
            vec![("w.toml", "base = \"nowhere.toml\"\n".into())],
            "sweep {d}/w.toml --quiet --out {d}/out",
            &["nowhere.toml"],
        ),
        // Calibration files (perceive --calib).
        perceive(
            "calibration nan",
            calibration(|t| {
                let i = t.find("k = [[").unwrap() + "k = [[".len();
                let j = i + t[i..].find(',').unwrap();
                format!("{}nan{}", &t[..i], &t[j..])
            }),
            None,
            &["calib.toml", "cam0", "`k[0][0]` = NaN"],
        ),
        perceive(
            "calibration inf translation",
            calibration(|t| t.replacen("rig_from_camera = [[", "rig_from_camera = [[inf, ", 1)),
            None,
            &["calib.toml"],
        ),
        perceive("calibration no camera", "[rig]\nbaseline_m = 0.3\n".into(), None, &["calib.toml", "camera"]),
        perceive(
            "calibration duplicate names",
            calibration(|t| t.replace("name = \"cam1\"", "name = \"cam0\"")),
            None,
            &["calib.toml", "two cameras are named `cam0`"],
        ),
        perceive(
            "calibration distortion 7",
            calibration(|t| {
                let i = t.find("distortion = [").unwrap() + "distortion = [".len();
                format!("{}1, 2, {}", &t[..i], &t[i..])
            }),
            None,
            &["calib.toml", "distortion", "at most 5"],
        ),
        perceive(
            "calibration distortion 1e300",
            calibration(|t| t.replacen("distortion = [", "distortion = [1e300, ", 1).replacen(", 0]", "]", 1)),
            None,
            &["calib.toml", "distortion[0]", "at most 10"],
        ),
        perceive("calibration width 0", calibration(|t| t.replacen("width = 1024", "width = 0", 1)), None, &["calib.toml", "width"]),
        perceive(
            "calibration width huge",
            calibration(|t| t.replacen("width = 1024", "width = 1000000", 1)),
            None,
            &["calib.toml", "16384"],
        ),
        perceive("calibration malformed", "[[camera]\nname = \"cam0\"\n".into(), None, &["calib.toml"]),
        case("calibration missing", frames(), "perceive --images {d}/images --calib {d}/none.toml --quiet --out {d}/out", &["none.toml"]),
        // Pipeline configurations (perceive --config).
        perceive(
            "config threshold 7",
            calibration(|t| t),
            Some("[hypotheses]\nprobability_threshold = 7.0\n"),
            &["pipeline.toml", "hypotheses.probability_threshold", "[0, 1]"],
        ),
        perceive("config unknown key", calibration(|t| t), Some("[hypotheses]\nthreshold = 0.3\n"), &["pipeline.toml", "threshold"]),
        perceive(
            "config grid estimate",
            calibration(|t| t),
            Some("[ground]\nx_min_m = -3.0\nx_max_m = 3.0\ny_min_m = -3.0\ny_max_m = 3.0\nm_per_px = 0.0001\n"),
            &["pipeline.toml", "ground.m_per_px", "pixels", "GB"],
        ),
        perceive(
            "config min toes 0",
            calibration(|t| t),
            Some("[hypotheses]\nmin_height_toes = 0\n"),
            &["pipeline.toml", "hypotheses.min_height_toes"],
        ),
        perceive("config gamma 0", calibration(|t| t), Some("[probability]\ngamma = 0.0\n"), &["pipeline.toml", "probability.gamma"]),
        // Image folders and times.csv.
        case("perceive fps 0", frames(), "perceive --images {d}/images --calib {d}/c.toml --fps 0 --out {d}/out", &["--fps 0", "1000"]),
        case("perceive fps nan", frames(), "perceive --images {d}/images --calib {d}/c.toml --fps NaN --out {d}/out", &["--fps", "1000"]),
        case(
            "perceive images missing",
            vec![("calib.toml", calibration(|t| t))],
            "perceive --images {d}/nowhere --calib {d}/calib.toml --quiet --out {d}/out",
            &["nowhere"],
        ),
    ];
    let mut with_times = frames();
    with_times.push(("calib.toml", calibration(|t| t)));
    with_times.push(("images/times.csv", "index,t_s\n0,zero\n".into()));
    v.push(case(
        "times.csv bad time",
        with_times,
        "perceive --images {d}/images --calib {d}/calib.toml --quiet --out {d}/out",
        &["times.csv", "line 2", "zero"],
    ));
    let mut nan_times = frames();
    nan_times.push(("calib.toml", calibration(|t| t)));
    nan_times.push(("images/times.csv", "0,nan\n".into()));
    v.push(case(
        "times.csv nan",
        nan_times,
        "perceive --images {d}/images --calib {d}/calib.toml --quiet --out {d}/out",
        &["times.csv", "line 1", "not finite"],
    ));
    let mut no_frames = vec![("calib.toml", calibration(|t| t))];
    no_frames.push(("images/readme.txt", "no frames here".into()));
    v.push(case(
        "perceive no frame folders",
        no_frames,
        "perceive --images {d}/images --calib {d}/calib.toml --quiet --out {d}/out",
        &["images"],
    ));
    // calibrate: the tiny frames, a prior (1024 x 768) and, where given, a config.
    let calibrate = |name: &'static str, prior: String, config: Option<&str>, args: &'static str, expect: &'static [&'static str]| {
        let mut files = frames();
        files.push(("prior.toml", prior));
        files.extend(config.map(|c| ("oc.toml", c.to_owned())));
        case(name, files, args, expect)
    };
    let plain = "calibrate --images {d}/images --prior {d}/prior.toml --out {d}/out";
    v.push(calibrate(
        "calibrate wrong-size prior",
        calibration(|t| t),
        None,
        plain,
        &["cam0.png", "32 x 24 px", "1024 x 768 px", "prior.toml"],
    ));
    v.push(calibrate(
        "calibrate timesteps 0",
        calibration(|t| t),
        None,
        "calibrate --images {d}/images --prior {d}/prior.toml --timesteps 0 --out {d}/out",
        &["--timesteps 0"],
    ));
    v.push(calibrate(
        "calibrate frame missing",
        calibration(|t| t),
        None,
        "calibrate --images {d}/images --prior {d}/prior.toml --frame 999 --out {d}/out",
        &["000999"],
    ));
    v.push(calibrate(
        "calibrate out is the prior's folder",
        calibration(|t| t),
        None,
        "calibrate --images {d}/images --prior {d}/prior.toml --out {d}",
        &["holds this command's input", "--force"],
    ));
    v.push(calibrate(
        "calibrate negative baseline",
        calibration(|t| t.replace("baseline_m = ", "baseline_m = -")),
        None,
        plain,
        &["prior.toml", "baseline_m"],
    ));
    let with_config = "calibrate --images {d}/images --prior {d}/prior.toml --config {d}/oc.toml --out {d}/out";
    for (name, body, expect) in [
        ("calibrate config ransac 1e12", "ransac_iterations = 1000000000000\n", &["oc.toml", "ransac_iterations"]),
        ("calibrate config clahe tiles 0", "clahe_tiles = 0\n", &["oc.toml", "clahe_tiles"]),
        ("calibrate config ratio 2", "ratio = 2.0\n", &["oc.toml", "ratio"]),
        ("calibrate config unknown key", "ransac_iters = 10\n", &["oc.toml", "ransac_iters"]),
    ] {
        v.push(calibrate(name, calibration(|t| t), Some(body), with_config, expect));
    }
    // Output folders.
    v.push(case(
        "out is a file",
        vec![("out", "a file".into())],
        "run {repo}/scenarios/default.toml --perception oracle --out {d}/out",
        &["is a file"],
    ));
    v.push(case(
        "out holds foreign files",
        vec![("out/thesis.pdf", "x".into())],
        "run {repo}/scenarios/default.toml --perception oracle --out {d}/out",
        &["holds no harvest-twin output", "--force"],
    ));
    v.push(case(
        "run into a render folder",
        vec![("out/.harvest-twin-output.json", "{\"kind\": \"render\"}".into())],
        "run {repo}/scenarios/default.toml --perception oracle --out {d}/out",
        &["holds the output of `harvest-twin render`, not `run`"],
    ));
    v.push(case(
        "sweep into a run folder",
        vec![("out/events.jsonl", String::new())],
        "sweep {repo}/sweeps/ci.toml --quiet --out {d}/out",
        &["holds the output of `harvest-twin run`, not `sweep`"],
    ));
    v.push(case(
        "dataset of another configuration",
        vec![("out/.harvest-twin-output.json", "{\"kind\": \"dataset\"}".into()), ("out/dataset.json", "{\"seed\": 99}".into())],
        "dataset {repo}/scenarios/dataset.toml --quiet --out {d}/out",
        &["holds a dataset of another configuration", "seed", "--force"],
    ));
    v.push(case(
        "merge into its own shard",
        vec![("out/.harvest-twin-output.json", "{\"kind\": \"sweep\"}".into()), ("out/sweep.json", "{}".into())],
        "sweep-merge {d}/out {d}/out",
        &["holds this command's input"],
    ));
    v.push(case(
        "merge of a folder without a sweep",
        vec![("shard/x", String::new())],
        "sweep-merge {d}/merged {d}/shard",
        &["sweep.json"],
    ));
    v
}

#[test]
fn every_bad_input_is_refused_clearly() {
    let root = std::env::temp_dir().join(format!("bad_inputs_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let repo = repo();
    let mut problems = Vec::new();
    let all = cases();
    for (i, c) in all.iter().enumerate() {
        let d = root.join(format!("{i:03}"));
        std::fs::create_dir_all(&d).unwrap();
        for (rel, content) in &c.files {
            let p = d.join(rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            if rel.ends_with(".png") {
                image::RgbImage::from_pixel(32, 24, image::Rgb([90, 80, 60])).save(&p).unwrap();
            } else {
                std::fs::write(&p, content).unwrap();
            }
        }
        let args: Vec<String> = c
            .args
            .split_whitespace()
            .map(|a| a.replace("{d}", &d.display().to_string()).replace("{repo}", &repo.display().to_string()))
            .collect();
        let o = Command::new(env!("CARGO_BIN_EXE_harvest-twin")).args(&args).env("XDG_RUNTIME_DIR", "/tmp").output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        let mut why = Vec::new();
        if !matches!(code, Some(1 | 2)) {
            why.push(format!("exit status {code:?}"));
        }
        if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") || stderr.contains("internal error") {
            why.push("a panic".into());
        }
        for e in c.expect {
            if !stderr.contains(e) {
                why.push(format!("no `{e}` in the message"));
            }
        }
        if !why.is_empty() {
            problems.push(format!("{} ({}): {}\n    {}", c.name, args.join(" "), why.join(", "), stderr.trim().replace('\n', "\n    ")));
        }
    }
    assert!(all.len() >= 80, "the table holds {} cases", all.len());
    assert!(problems.is_empty(), "{} of {} cases:\n{}", problems.len(), all.len(), problems.join("\n"));
    println!("{} bad inputs refused clearly", all.len());
    let _ = std::fs::remove_dir_all(&root);
}
