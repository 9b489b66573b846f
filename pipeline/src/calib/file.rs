//! The calibration file: the one reader ([`Calibration::load`], [`Calibration::from_toml_str`])
//! and the one writer ([`Calibration::to_toml_with`] and its shorthands).
//!
//! Reading goes through serde. Writing is formatted here because the file's spelling of
//! numbers is part of its format: `harvest-twin render` writes Rust's shortest round-trip
//! decimals (`1014`, `0.45`, [`FloatStyle::Plain`]) and `harvest-twin calibrate` the
//! camera tables in Rust's `Debug` spelling (`1014.0`, [`FloatStyle::Debug`]); the `toml`
//! serializer spells them differently again. Every finite value reads back bit for bit,
//! except that [`FloatStyle::Plain`] writes −0.0 as `-0`, which TOML reads as the integer
//! 0, so it reads back as +0.0.

use super::{CalibError, Calibration, Camera, Distortion, Rig};
use nalgebra::{Matrix3, Matrix4};
use serde::Deserialize;
use std::fmt::Write;
use std::path::Path;

/// A value that parses from TOML but whose fields are checked afterwards.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    name: String,
    width: u32,
    height: u32,
    k: [[f64; 3]; 3],
    distortion: Vec<f64>,
    rig_from_camera: [[f64; 4]; 4],
}

#[derive(Debug, Deserialize)]
struct CalibToml {
    #[serde(default)]
    camera: Vec<toml::Value>,
    rig: Option<toml::Value>,
}

/// How the writer spells the numbers of the camera tables (the `[rig]` table is always
/// [`FloatStyle::Plain`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloatStyle {
    /// Rust's `Display`: the shortest decimal that reads back as the value, integers
    /// without a fraction (`1014`, `0`, `-0.45`), as `harvest-twin render` writes;
    /// integral values of 2^63 and more in `Debug` spelling (`1e300`), which TOML reads
    /// as a float.
    Plain,
    /// Rust's `Debug`: the same digits, integers with `.0` and very small or large
    /// values in exponent form (`1014.0`, `1e-7`), as `harvest-twin calibrate` writes.
    Debug,
}

/// Integral values from here on are written in exponent form by [`FloatStyle::Plain`]:
/// 2^63, past which TOML's 64-bit integers cannot hold them.
const PLAIN_INTEGER_LIMIT: f64 = 9_223_372_036_854_775_808.0;

impl FloatStyle {
    fn fmt(self, v: f64) -> String {
        match self {
            // An integral value past i64 would be spelt as a TOML integer that overflows.
            Self::Plain if v.fract() == 0.0 && v.abs() >= PLAIN_INTEGER_LIMIT => format!("{v:?}"),
            Self::Plain => format!("{v}"),
            Self::Debug => format!("{v:?}"),
        }
    }

    fn list(self, values: &[f64]) -> String {
        values.iter().map(|&v| self.fmt(v)).collect::<Vec<_>>().join(", ")
    }

    fn rows<const R: usize, const C: usize>(self, rows: [[f64; C]; R]) -> String {
        rows.iter().map(|r| format!("[{}]", self.list(r))).collect::<Vec<_>>().join(", ")
    }
}

impl Calibration {
    /// Reads and validates a calibration file; every error names the file.
    ///
    /// # Errors
    /// [`CalibError::Io`] when the file cannot be read, otherwise [`CalibError::File`]
    /// holding the error of [`Calibration::from_toml_str`] (which names the camera or key).
    pub fn load(path: &Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|cause| CalibError::Io { path: path.display().to_string(), cause })?;
        Self::from_toml_str(&text).map_err(|e| CalibError::File { path: path.display().to_string(), cause: Box::new(e) })
    }

    /// Reads and validates a calibration file, with the errors of [`Calibration::from_toml_str`]
    /// as they are (only [`CalibError::Io`] names the file; [`Calibration::load`] names it
    /// in every error).
    ///
    /// # Errors
    /// [`CalibError::Io`] when the file cannot be read, otherwise as [`Calibration::from_toml_str`].
    pub fn from_file(path: &Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|cause| CalibError::Io { path: path.display().to_string(), cause })?;
        Self::from_toml_str(&text)
    }

    /// Parses and validates calibration TOML: the cameras and the `[rig]` table.
    ///
    /// # Errors
    /// [`CalibError::Parse`] naming the camera or `rig` and the key (or two cameras of one
    /// name), [`CalibError::CameraCount`] when there is no camera, and the validation
    /// errors of [`Camera::new`].
    pub fn from_toml_str(text: &str) -> Result<Self, CalibError> {
        let file: CalibToml = toml::from_str(text).map_err(|e| CalibError::Parse { what: "file".into(), message: e.to_string() })?;
        if file.camera.is_empty() {
            return Err(CalibError::CameraCount { found: 0, expected: 3 });
        }
        let rig = match file.rig {
            Some(value) => {
                value.try_into().map_err(|e: toml::de::Error| CalibError::Parse { what: "rig".into(), message: e.to_string() })?
            }
            None => Rig::default(),
        };
        for (key, value) in [("bar_height_m", rig.bar_height_m), ("baseline_m", rig.baseline_m)] {
            if let Some(v) = value
                && !(v.is_finite() && v > 0.0)
            {
                return Err(CalibError::Parse { what: "rig".into(), message: format!("`rig.{key}` = {v} must be a finite length > 0 m") });
            }
        }
        let cameras: Vec<Camera> =
            file.camera.into_iter().enumerate().map(|(i, value)| camera_from_toml(i, value)).collect::<Result<_, _>>()?;
        // Images are found by camera name: two cameras of one name could not be told apart.
        for (i, c) in cameras.iter().enumerate() {
            if cameras[..i].iter().any(|o| o.name == c.name) {
                return Err(CalibError::Parse { what: format!("camera[{i}]"), message: format!("two cameras are named `{}`", c.name) });
            }
        }
        Ok(Self { cameras, rig })
    }

    /// The calibration file: `header` as comment lines (`# ` each, then a blank line; nothing
    /// when empty), the `[rig]` table with the keys that are set (none: no table), then one
    /// `[[camera]]` table per camera, numbers of the camera tables spelt in `style`.
    #[must_use]
    pub fn to_toml_with(&self, header: &[&str], style: FloatStyle) -> String {
        let mut s = String::new();
        for line in header {
            let _ = writeln!(s, "# {line}");
        }
        if !header.is_empty() {
            s.push('\n');
        }
        write_rig(&mut s, &self.rig);
        write_cameras(&mut s, &self.cameras, style);
        s
    }

    /// [`Calibration::to_toml_with`] in [`FloatStyle::Plain`]: for the cameras and rig of
    /// `harvest-twin render`, with its two header lines, the text it writes.
    #[must_use]
    pub fn to_toml(&self, header: &[&str]) -> String {
        self.to_toml_with(header, FloatStyle::Plain)
    }

    /// Writes [`Calibration::to_toml`] to `path`.
    ///
    /// # Errors
    /// [`CalibError::Io`] naming the file.
    pub fn write(&self, path: &Path, header: &[&str]) -> Result<(), CalibError> {
        std::fs::write(path, self.to_toml(header)).map_err(|cause| CalibError::Io { path: path.display().to_string(), cause })
    }

    /// The `[[camera]]` tables only, in [`FloatStyle::Debug`] (no header, no `[rig]`): the
    /// shortest file a reader accepts, as tests write it.
    #[must_use]
    pub fn to_toml_string(&self) -> String {
        let mut s = String::new();
        write_cameras(&mut s, &self.cameras, FloatStyle::Debug);
        s
    }
}

/// Camera `i` of the file: parsed, distortion padded to five coefficients, validated.
fn camera_from_toml(i: usize, value: toml::Value) -> Result<Camera, CalibError> {
    let raw: CameraToml =
        value.try_into().map_err(|e: toml::de::Error| CalibError::Parse { what: format!("camera[{i}]"), message: e.to_string() })?;
    if raw.distortion.len() > 5 {
        return Err(CalibError::BadValue {
            camera: raw.name,
            message: format!("distortion has {} coefficients, at most 5 (k1 k2 p1 p2 k3)", raw.distortion.len()),
        });
    }
    let d = |j: usize| raw.distortion.get(j).copied().unwrap_or(0.0);
    let distortion = Distortion { k1: d(0), k2: d(1), p1: d(2), p2: d(3), k3: d(4) };
    let k = Matrix3::from_fn(|r, c| raw.k[r][c]);
    let m = Matrix4::from_fn(|r, c| raw.rig_from_camera[r][c]);
    Camera::new(raw.name, raw.width, raw.height, k, distortion, m)
}

/// The `[rig]` table and a blank line, when it has a key.
fn write_rig(s: &mut String, rig: &Rig) {
    let keys = [("bar_height_m", rig.bar_height_m), ("baseline_m", rig.baseline_m)];
    if keys.iter().all(|(_, v)| v.is_none()) {
        return;
    }
    s.push_str("[rig]\n");
    for (key, value) in keys {
        if let Some(v) = value {
            let _ = writeln!(s, "{key} = {}", FloatStyle::Plain.fmt(v));
        }
    }
    s.push('\n');
}

/// One `[[camera]]` table per camera, each followed by a blank line.
fn write_cameras(s: &mut String, cameras: &[Camera], style: FloatStyle) {
    for c in cameras {
        let _ = writeln!(s, "[[camera]]\nname = \"{}\"\nwidth = {}\nheight = {}", c.name, c.width, c.height);
        let k: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|col| c.k[(r, col)]));
        let _ = writeln!(s, "k = [{}]", style.rows(k));
        let d = c.distortion;
        let _ = writeln!(s, "distortion = [{}]", style.list(&[d.k1, d.k2, d.p1, d.p2, d.k3]));
        let m: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|col| c.rig_from_camera[(r, col)]));
        let _ = writeln!(s, "rig_from_camera = [{}]\n", style.rows(m));
    }
}
