//! Scenario files (TOML, strict): every section deserialises straight into the
//! parameter struct of the crate that owns it, and an unknown or malformed key is an
//! error naming the file and the key's dotted path.

use std::path::{Path, PathBuf};

use render::{CameraParams, LightingParams};
use scenes::{BedParams, TractorParams};
use serde::{Deserialize, Serialize};

/// The longest run a scenario may ask for (`run.duration_s`), seconds: an hour of
/// simulated time is 108 000 frames at 30 Hz.
pub const MAX_DURATION_S: f32 = 3600.0;

/// Run settings (`[run]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunParams {
    /// Seed of the bed, the sensor noise and every random draw of the run.
    pub seed: u64,
    /// Camera frame rate, hertz (the closed loop's period).
    pub camera_rate_hz: f32,
    /// Simulated duration, seconds; `None`: the whole pass (`render`: until the
    /// cameras have passed the bed; `run`: until the last spear has left the robot's
    /// workspace and thrown spears have landed).
    pub duration_s: Option<f32>,
    /// Delay from a frame to the targets the pipeline found in it, s; `None` (the
    /// default): the pipeline step's measured wall time. A fixed latency makes a
    /// closed-loop run reproducible to the bit.
    pub pipeline_latency_s: Option<f64>,
    /// The calibration the pipeline runs with (closed loop).
    pub calibration: CalibrationSource,
    /// `calibration = "online"`: rotation of each camera of the starting prior away from
    /// its true mount, radians (about a seeded axis per camera).
    pub calibration_error_rad: f64,
    /// `calibration = "online"`: shift of each camera of the starting prior away from its
    /// true mount, metres (along a seeded direction per camera).
    pub calibration_error_m: f64,
    /// `calibration = "online"`: calibration updates per second of simulated time (one
    /// every round(camera_rate_hz / rate) frames, the first at frame 0).
    pub calibration_rate_hz: f64,
    /// `calibration = "online"`: the pipeline runs with the mean of the last this many
    /// successful updates (`pipeline::online_calib::mean_calibration`); 1 uses each
    /// update as it comes.
    pub calibration_window: usize,
    /// `calibration = "online"`: consecutive camera frames each update adjusts together
    /// (the update frame and the ones just before it; `pipeline::online_calib::calibrate_sequence`).
    pub calibration_timesteps: usize,
    /// Also search the offline optimum of the pass (`harvest.optimum` in report.json:
    /// the most harvestable spears any cut order could cut, `sim::cut_order`); it
    /// takes up to about a minute on a dense bed.
    pub optimum: bool,
}

impl Default for RunParams {
    fn default() -> Self {
        Self {
            seed: 1,
            camera_rate_hz: 30.0,
            duration_s: None,
            pipeline_latency_s: None,
            calibration: CalibrationSource::True,
            calibration_error_rad: 0.017_453_292_519_943_295,
            calibration_error_m: 0.01,
            calibration_rate_hz: 1.0,
            calibration_window: 8,
            calibration_timesteps: 6,
            optimum: false,
        }
    }
}

/// Where the closed loop's pipeline gets its calibration (`run.calibration`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationSource {
    /// The renderer's true intrinsics and camera mounts.
    #[default]
    True,
    /// The true mounts perturbed by `run.calibration_error_rad` / `run.calibration_error_m`,
    /// refined by the online extrinsic calibration ([`pipeline::online_calib`]) every
    /// `1 / run.calibration_rate_hz` s of simulated time; a failed update keeps the
    /// previous calibration.
    Online,
}

/// A scenario: the bed, the light, the cameras, the tractor and the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Short name used in reports (defaults to the file stem).
    pub name: String,
    /// One line saying what the scenario is for.
    pub description: String,
    /// The bed (`[bed]`, `[bed.soil]`, `[bed.spears]`, `[bed.weeds]`).
    pub bed: BedParams,
    /// Light (`[lighting]`).
    pub lighting: LightingParams,
    /// The three cameras' settings (`[cameras]`).
    pub cameras: CameraParams,
    /// Tractor motion and vibration (`[tractor]`, `[tractor.vibration]`).
    pub tractor: TractorParams,
    /// Run settings (`[run]`).
    pub run: RunParams,
    /// The robot (`[robot]`, `[robot.limits]`, `[robot.swing]`, ...).
    pub robot: sim::robot_params::RobotParams,
    /// Ground-truth targets for `--perception oracle` (`[oracle]`).
    pub oracle: sim::oracle::OracleParams,
    /// Physics settings (`[physics]`).
    pub physics: sim::world::PhysicsParams,
    /// The perception pipeline's thresholds and settings (`[pipeline]`, `[pipeline.hypotheses]`, ...).
    pub pipeline: pipeline::PipelineConfig,
    /// Pass criteria checked after a run (`[gate]`).
    pub gate: crate::gate::Gate,
    /// Faults injected between the cameras and the pipeline (`[faults]`; all off by
    /// default).
    pub faults: crate::closed_loop::faults::Faults,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "default".into(),
            description: String::new(),
            bed: BedParams::default(),
            lighting: LightingParams::default(),
            cameras: CameraParams::default(),
            tractor: TractorParams::default(),
            run: RunParams::default(),
            robot: sim::robot_params::RobotParams::default(),
            oracle: sim::oracle::OracleParams::default(),
            physics: sim::world::PhysicsParams::default(),
            pipeline: pipeline::PipelineConfig::default(),
            gate: crate::gate::Gate::default(),
            faults: crate::closed_loop::faults::Faults::default(),
        }
    }
}

/// A scenario file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax error or a key that does not fit the schema.
    #[error("{}: key `{key}`: {message}", path.display())]
    Key {
        /// The file.
        path: PathBuf,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value out of its range.
    #[error("{}: {message}", path.display())]
    Value {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
}

impl Scenario {
    /// Loads and validates a scenario file.
    ///
    /// # Errors
    /// [`ScenarioError`] naming the file and, where it applies, the key.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read { path: path.to_owned(), source })?;
        let mut s = Self::from_toml(&text, path)?;
        if s.name == Scenario::default().name || s.name.is_empty() {
            s.name = path.file_stem().map_or_else(|| "scenario".into(), |n| n.to_string_lossy().into_owned());
        }
        Ok(s)
    }

    /// Parses and validates scenario TOML; `path` only names the source in errors.
    ///
    /// # Errors
    /// [`ScenarioError::Key`] for syntax errors and unknown keys, [`ScenarioError::Value`]
    /// for values out of range.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let de = toml::Deserializer::parse(text).map_err(|e| ScenarioError::Key {
            path: path.to_owned(),
            key: String::new(),
            message: e.to_string(),
        })?;
        let s: Scenario = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            ScenarioError::Key { path: path.to_owned(), key, message: e.into_inner().message().to_owned() }
        })?;
        s.validate().map_err(|message| ScenarioError::Value { path: path.to_owned(), message })?;
        Ok(s)
    }

    /// Checks every section's values.
    ///
    /// # Errors
    /// A message naming the first invalid key.
    pub fn validate(&self) -> Result<(), String> {
        self.bed.validate().map_err(|e| e.to_string())?;
        self.cameras.validate().map_err(|e| e.to_string())?;
        self.lighting.validate().map_err(|e| e.to_string())?;
        let t = &self.tractor;
        let v = &t.vibration;
        for (key, value, ok, reason) in t.speed_checks() {
            if !ok {
                return Err(format!("invalid value for `{key}`: {value} ({reason})"));
            }
        }
        let checks: [(&str, f32, bool, &str); 7] = [
            (
                "tractor.encoder_noise_m_per_m",
                t.encoder_noise_m_per_m,
                (0.0..=0.5).contains(&t.encoder_noise_m_per_m),
                "must be in [0, 0.5] (metres of error per metre travelled)",
            ),
            ("tractor.start_x_m", t.start_x_m, t.start_x_m.is_finite(), "must be finite"),
            (
                "tractor.vibration.pitch_amplitude_rad",
                v.pitch_amplitude_rad,
                v.pitch_amplitude_rad >= 0.0 && v.pitch_amplitude_rad < 0.2,
                "must be in [0, 0.2) rad",
            ),
            (
                "tractor.vibration.roll_amplitude_rad",
                v.roll_amplitude_rad,
                v.roll_amplitude_rad >= 0.0 && v.roll_amplitude_rad < 0.2,
                "must be in [0, 0.2) rad",
            ),
            (
                "tractor.vibration.heave_amplitude_m",
                v.heave_amplitude_m,
                v.heave_amplitude_m >= 0.0 && v.heave_amplitude_m < 0.1,
                "must be in [0, 0.1) m",
            ),
            ("tractor.vibration.frequency_hz", v.frequency_hz, v.frequency_hz > 0.0 && v.frequency_hz < 100.0, "must be in (0, 100) Hz"),
            (
                "run.camera_rate_hz",
                self.run.camera_rate_hz,
                self.run.camera_rate_hz > 0.0 && self.run.camera_rate_hz <= 1000.0,
                "must be in (0, 1000] Hz",
            ),
        ];
        for (key, value, ok, reason) in checks {
            if !ok || !value.is_finite() {
                return Err(format!("invalid value for `{key}`: {value} ({reason})"));
            }
        }
        if let Some(l) = self.run.pipeline_latency_s
            && !(0.0..10.0).contains(&l)
        {
            return Err(format!("invalid value for `run.pipeline_latency_s`: {l} (must be in [0, 10) s)"));
        }
        let r = &self.run;
        if !(r.calibration_error_rad.is_finite() && (0.0..0.2).contains(&r.calibration_error_rad)) {
            return Err(format!("invalid value for `run.calibration_error_rad`: {} (must be in [0, 0.2) rad)", r.calibration_error_rad));
        }
        if !(r.calibration_error_m.is_finite() && (0.0..0.1).contains(&r.calibration_error_m)) {
            return Err(format!("invalid value for `run.calibration_error_m`: {} (must be in [0, 0.1) m)", r.calibration_error_m));
        }
        if !(r.calibration_rate_hz.is_finite() && r.calibration_rate_hz > 0.0 && r.calibration_rate_hz <= f64::from(r.camera_rate_hz)) {
            return Err(format!(
                "invalid value for `run.calibration_rate_hz`: {} (must be in (0, run.camera_rate_hz] Hz)",
                r.calibration_rate_hz
            ));
        }
        if !(1..=30).contains(&r.calibration_timesteps) {
            return Err(format!("invalid value for `run.calibration_timesteps`: {} (must be in 1..=30 frames)", r.calibration_timesteps));
        }
        if !(1..=1000).contains(&r.calibration_window) {
            return Err(format!("invalid value for `run.calibration_window`: {} (must be in 1..=1000 updates)", r.calibration_window));
        }
        if let Some(d) = self.run.duration_s
            && !(d > 0.0 && d <= MAX_DURATION_S)
        {
            return Err(format!("invalid value for `run.duration_s`: {d} (must be in (0, {MAX_DURATION_S}] s)"));
        }
        // A start beyond the bed's end (or far before its start) can only be a mistake:
        // the cameras would see no bed.
        let start = self.tractor.start_x_m;
        if !(-10.0..self.bed.length_m).contains(&start) {
            return Err(format!(
                "invalid value for `tractor.start_x_m`: {start} (must be in [-10, bed.length_m = {}) m: the rig starts on or before the bed)",
                self.bed.length_m
            ));
        }
        self.robot.validate().map_err(|e| e.to_string())?;
        self.physics.validate().map_err(|e| e.to_string())?;
        self.oracle.validate().map_err(|e| e.to_string())?;
        self.pipeline.validate().map_err(|e| format!("invalid value for `pipeline.{}`: {} ({})", e.key, e.value, e.reason))?;
        self.gate.validate()?;
        self.faults.validate()?;
        Ok(())
    }

    /// Duration of a pass, seconds: `run.duration_s`, or the time until the cameras'
    /// viewed region (up to 0.85 m ahead of the bar) has passed the end of the bed.
    #[must_use]
    pub fn duration_s(&self) -> f32 {
        self.run.duration_s.unwrap_or_else(|| self.pass_duration_s())
    }

    /// Time until the cameras' viewed region has passed the end of the bed, seconds
    /// (the pass without `run.duration_s`).
    #[must_use]
    pub fn pass_duration_s(&self) -> f32 {
        (self.bed.length_m + 0.25 - self.tractor.start_x_m) / self.tractor.speed_m_per_s
    }

    /// Number of camera frames in a pass.
    #[must_use]
    pub fn frame_count(&self) -> usize {
        (self.duration_s() * self.run.camera_rate_hz).floor() as usize + 1
    }

    /// Number of camera frames until the cameras have passed the bed (the most a render
    /// can show of it).
    #[must_use]
    pub fn pass_frame_count(&self) -> usize {
        (self.pass_duration_s() * self.run.camera_rate_hz).floor() as usize + 1
    }
}
