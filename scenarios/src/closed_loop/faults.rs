//! Faults in the loop (`[faults]` of a scenario): what goes wrong on a real harvester's
//! cameras and rig, injected between the renderer and the perception pipeline.
//!
//! - `dropout`: a camera delivers no image from `from_s` to `to_s`; the pipeline step of
//!   such a frame is skipped (three views are needed), its tracks predicted across it.
//! - `frozen`: a camera delivers its last image again (a hung driver) from `from_s` to
//!   `to_s`.
//! - `dark`, `overexposed`: a camera's frames from `from_s` to `to_s` with their light
//!   scaled by `gain` in linear light (0.15: an iris closing; 6: auto-exposure run away),
//!   clipped at white.
//! - `dirt`: a semi-opaque smudge of mud on a lens: the image blended towards a
//!   soil-brown colour, `opacity` at the centre falling smoothly to 0 at `radius`
//!   (a fraction of the image width) around `centre` (fractions of width and height).
//! - `jitter`: the time stamp given to the pipeline is the frame's time plus Gaussian
//!   noise of `sd_s` (a free-running camera clock, a USB queue).
//! - `led`: one of the four LED lights fails at `at_s` and stays off.
//! - `drift`: a camera's mount rotates about the camera's x axis (it pitches) at
//!   `rate_rad_per_s` from `from_s` on, while the pipeline keeps the calibration it
//!   started with.
//!
//! Every fault is off by default (a window with `to_s <= from_s`, a `gain` of 1, an
//! `opacity` of 0, `sd_s` 0, no `at_s`, a rate of 0), so a scenario without `[faults]`
//! runs exactly as before. `only` selects one fault of those configured (`"none"` turns
//! them all off), so that one scenario file serves a sweep over the faults one at a time.
//! The oracle (`--perception oracle`) sees no camera, so faults do not apply to it.

use std::borrow::Cow;

use glam::Affine3A;
use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Which of the configured faults act (`faults.only`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Only {
    /// Every configured fault.
    #[default]
    All,
    /// None.
    None,
    /// `[faults.dropout]` alone.
    Dropout,
    /// `[faults.frozen]` alone.
    Frozen,
    /// `[faults.dark]` alone.
    Dark,
    /// `[faults.overexposed]` alone.
    Overexposed,
    /// `[faults.dirt]` alone.
    Dirt,
    /// `[faults.jitter]` alone.
    Jitter,
    /// `[faults.led]` alone.
    Led,
    /// `[faults.drift]` alone.
    Drift,
}

/// A camera and a time window, seconds of simulated time: `[from_s, to_s)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Window {
    /// Camera index, 0-2 (cam0, cam1, cam2).
    pub camera: usize,
    /// Start, s.
    pub from_s: f64,
    /// End, s (`<= from_s`: off).
    pub to_s: f64,
}

impl Default for Window {
    fn default() -> Self {
        Self { camera: 0, from_s: 0.0, to_s: 0.0 }
    }
}

impl Window {
    /// Whether the window covers `t_s`.
    #[must_use]
    pub fn covers(&self, t_s: f64) -> bool {
        t_s >= self.from_s && t_s < self.to_s
    }

    fn active(&self) -> bool {
        self.to_s > self.from_s
    }
}

/// A camera's light scaled over a window (`[faults.dark]`, `[faults.overexposed]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Exposure {
    /// Camera index, 0-2.
    pub camera: usize,
    /// Start, s.
    pub from_s: f64,
    /// End, s (`<= from_s`: off).
    pub to_s: f64,
    /// Factor on the light in linear units (1: off).
    pub gain: f64,
}

impl Exposure {
    fn window(&self) -> Window {
        Window { camera: self.camera, from_s: self.from_s, to_s: self.to_s }
    }

    fn active(&self) -> bool {
        self.window().active() && (self.gain - 1.0).abs() > 1e-12
    }

    /// Whether it acts on camera `camera`'s frame at `t_s`.
    fn acts_on(&self, camera: usize, t_s: f64) -> bool {
        self.active() && self.camera == camera && self.window().covers(t_s)
    }
}

impl Default for Exposure {
    fn default() -> Self {
        Self { camera: 0, from_s: 0.0, to_s: 0.0, gain: 1.0 }
    }
}

/// Mud on a lens (`[faults.dirt]`), for the whole run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dirt {
    /// Camera index, 0-2.
    pub camera: usize,
    /// Centre of the smudge as fractions of the image width and height.
    pub centre: [f64; 2],
    /// Radius as a fraction of the image width.
    pub radius: f64,
    /// Opacity at the centre, 0-1 (0: off).
    pub opacity: f64,
}

impl Default for Dirt {
    fn default() -> Self {
        Self { camera: 0, centre: [0.5, 0.5], radius: 0.15, opacity: 0.0 }
    }
}

/// Time-stamp noise (`[faults.jitter]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Jitter {
    /// Standard deviation of the time stamp's error, s (0: off).
    pub sd_s: f64,
}

/// One LED failing (`[faults.led]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Led {
    /// Light index, 0-3.
    pub light: usize,
    /// When it fails, s (unset: never).
    pub at_s: Option<f64>,
}

/// A camera mount pitching slowly (`[faults.drift]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Drift {
    /// Camera index, 0-2.
    pub camera: usize,
    /// Rotation rate about the camera's x axis, rad/s (0: off).
    pub rate_rad_per_s: f64,
    /// Start, s.
    pub from_s: f64,
}

/// The `[faults]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Which of the configured faults act.
    pub only: Only,
    /// Scales every fault (1: as configured; 0: none): windows last `severity` times
    /// as long, gains are raised to the power `severity`, the dirt's opacity (at most
    /// 1), the time-stamp noise and the drift rate are multiplied by it; the LED fails
    /// when `severity` > 0. A sweep over it measures what the faults cost as they grow.
    pub severity: f64,
    /// A camera delivers no image.
    pub dropout: Window,
    /// A camera repeats its last image.
    pub frozen: Window,
    /// A camera's frames too dark.
    pub dark: Exposure,
    /// A camera's frames over-exposed.
    pub overexposed: Exposure,
    /// Mud on a lens.
    pub dirt: Dirt,
    /// Time-stamp noise.
    pub jitter: Jitter,
    /// One LED fails.
    pub led: Led,
    /// A camera mount pitches.
    pub drift: Drift,
}

impl Default for Faults {
    fn default() -> Self {
        Self {
            only: Only::All,
            severity: 1.0,
            dropout: Window::default(),
            frozen: Window::default(),
            dark: Exposure::default(),
            overexposed: Exposure::default(),
            dirt: Dirt::default(),
            jitter: Jitter::default(),
            led: Led::default(),
            drift: Drift::default(),
        }
    }
}

/// The longest time a fault window may reach, s (the longest run).
const MAX_T_S: f64 = crate::scenario::MAX_DURATION_S as f64;

impl Faults {
    fn on(&self, which: Only) -> bool {
        self.only == Only::All || self.only == which
    }

    /// The faults as they act: `severity` applied (see [`Faults::severity`]).
    #[must_use]
    pub fn scaled(&self) -> Self {
        let k = self.severity;
        let window = |w: Window| Window { to_s: w.from_s + (w.to_s - w.from_s).max(0.0) * k, ..w };
        let exposure = |e: Exposure| {
            let w = window(e.window());
            Exposure { to_s: w.to_s, gain: e.gain.powf(k), ..e }
        };
        Self {
            only: self.only,
            severity: 1.0,
            dropout: window(self.dropout),
            frozen: window(self.frozen),
            dark: exposure(self.dark),
            overexposed: exposure(self.overexposed),
            dirt: Dirt { opacity: (self.dirt.opacity * k).min(1.0), ..self.dirt },
            jitter: Jitter { sd_s: self.jitter.sd_s * k },
            led: Led { at_s: if k > 0.0 { self.led.at_s } else { None }, ..self.led },
            drift: Drift { rate_rad_per_s: self.drift.rate_rad_per_s * k, ..self.drift },
        }
    }

    /// The names of the faults that act.
    #[must_use]
    pub fn active(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        let mut add = |on: bool, which: Only, name: &'static str| {
            if on && self.on(which) {
                v.push(name);
            }
        };
        add(self.dropout.active(), Only::Dropout, "dropout");
        add(self.frozen.active(), Only::Frozen, "frozen");
        add(self.dark.active(), Only::Dark, "dark");
        add(self.overexposed.active(), Only::Overexposed, "overexposed");
        add(self.dirt.opacity > 0.0, Only::Dirt, "dirt");
        add(self.jitter.sd_s > 0.0, Only::Jitter, "jitter");
        add(self.led.at_s.is_some(), Only::Led, "led");
        add(self.drift.rate_rad_per_s > 0.0, Only::Drift, "drift");
        v
    }

    /// Checks every value; the message names the key (`faults.…`) and its range.
    ///
    /// # Errors
    /// The first value out of its range.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |key: &str, v: String, range: &str| Err(format!("invalid value for `faults.{key}`: {v} (must be {range})"));
        if !(0.0..=10.0).contains(&self.severity) {
            return bad("severity", self.severity.to_string(), "in [0, 10]");
        }
        let scaled = self.scaled();
        for (key, w) in [
            ("dropout.to_s", scaled.dropout.to_s),
            ("frozen.to_s", scaled.frozen.to_s),
            ("dark.to_s", scaled.dark.to_s),
            ("overexposed.to_s", scaled.overexposed.to_s),
        ] {
            if w.is_nan() || w > MAX_T_S {
                return bad(key, w.to_string(), "in [0, 3600] s once scaled by `severity`");
            }
        }
        for (key, g) in [("dark.gain", scaled.dark.gain), ("overexposed.gain", scaled.overexposed.gain)] {
            if !(g > 0.0 && g <= 1000.0) {
                return bad(key, g.to_string(), "in (0, 1000] once raised to the power `severity`");
            }
        }
        if scaled.jitter.sd_s > 0.1 || scaled.drift.rate_rad_per_s > 0.1 {
            return bad("severity", self.severity.to_string(), "such that jitter.sd_s and drift.rate_rad_per_s stay <= 0.1 once scaled");
        }
        let time = |key: &str, v: f64| if (0.0..=MAX_T_S).contains(&v) { Ok(()) } else { bad(key, v.to_string(), "in [0, 3600] s") };
        let camera = |key: &str, c: usize| if c <= 2 { Ok(()) } else { bad(key, c.to_string(), "a camera index 0-2") };
        for (name, w) in
            [("dropout", self.dropout), ("frozen", self.frozen), ("dark", self.dark.window()), ("overexposed", self.overexposed.window())]
        {
            camera(&format!("{name}.camera"), w.camera)?;
            time(&format!("{name}.from_s"), w.from_s)?;
            time(&format!("{name}.to_s"), w.to_s)?;
        }
        for (name, e) in [("dark", self.dark), ("overexposed", self.overexposed)] {
            if !(e.gain > 0.0 && e.gain <= 100.0) {
                return bad(&format!("{name}.gain"), e.gain.to_string(), "in (0, 100]");
            }
        }
        let d = &self.dirt;
        camera("dirt.camera", d.camera)?;
        for (i, c) in d.centre.iter().enumerate() {
            if !(0.0..=1.0).contains(c) {
                return bad(&format!("dirt.centre[{i}]"), c.to_string(), "a fraction of the image in [0, 1]");
            }
        }
        if !(d.radius > 0.0 && d.radius <= 1.0) {
            return bad("dirt.radius", d.radius.to_string(), "a fraction of the image width in (0, 1]");
        }
        if !(0.0..=1.0).contains(&d.opacity) {
            return bad("dirt.opacity", d.opacity.to_string(), "in [0, 1]");
        }
        if !(0.0..=0.1).contains(&self.jitter.sd_s) {
            return bad("jitter.sd_s", self.jitter.sd_s.to_string(), "in [0, 0.1] s");
        }
        if self.led.light > 3 {
            return bad("led.light", self.led.light.to_string(), "a light index 0-3");
        }
        if let Some(t) = self.led.at_s {
            time("led.at_s", t)?;
        }
        camera("drift.camera", self.drift.camera)?;
        if !(0.0..=0.1).contains(&self.drift.rate_rad_per_s) {
            return bad("drift.rate_rad_per_s", self.drift.rate_rad_per_s.to_string(), "in [0, 0.1] rad/s");
        }
        time("drift.from_s", self.drift.from_s)
    }
}

/// What the faults did in a run (`report.json` `faults`), and what the closed loop
/// refused from the pipeline.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct FaultReport {
    /// The faults that acted (names as in `[faults]`).
    pub active: Vec<String>,
    /// Frames with a camera that delivered no image (their pipeline step skipped).
    pub frames_without_image: u64,
    /// Frames with a camera that repeated its last image.
    pub frames_frozen: u64,
    /// Frames with a too-dark camera.
    pub frames_dark: u64,
    /// Frames with an over-exposed camera.
    pub frames_overexposed: u64,
    /// Frames seen through a dirty lens.
    pub frames_dirty: u64,
    /// Frames whose time stamp was perturbed, and the largest error, s.
    pub frames_jittered: u64,
    /// Largest time-stamp error, s.
    pub jitter_max_abs_s: f64,
    /// Frames rendered with the failed LED off.
    pub frames_led_failed: u64,
    /// Largest rotation of the drifting mount, rad.
    pub drift_max_rad: f64,
    /// Pipeline steps that returned an error.
    pub pipeline_errors: u64,
    /// Targets the pipeline emitted with a non-finite position or height (refused).
    pub targets_non_finite: u64,
    /// Targets the pipeline emitted outside the bed (refused).
    pub targets_outside_bed: u64,
    /// Targets the pipeline emitted twice (the same track, or within 2 mm of an earlier
    /// target; refused).
    pub targets_duplicate: u64,
}

/// sRGB byte → linear light.
fn srgb_to_linear(v: u8) -> f64 {
    let c = f64::from(v) / 255.0;
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

/// Linear light → sRGB byte (clipped).
fn linear_to_srgb(l: f64) -> u8 {
    let l = l.clamp(0.0, 1.0);
    let c = if l <= 0.003_130_8 { 12.92 * l } else { 1.055 * l.powf(1.0 / 2.4) - 0.055 };
    (c * 255.0).round().clamp(0.0, 255.0) as u8
}

/// Scales an image's light by `gain` in linear units, clipping at white.
pub fn apply_gain(img: &mut RgbImage, gain: f64) {
    let lut: Vec<u8> = (0..=255u8).map(|v| linear_to_srgb(srgb_to_linear(v) * gain)).collect();
    for p in img.iter_mut() {
        *p = lut[usize::from(*p)];
    }
}

/// The colour of the mud on a dirty lens (sRGB).
pub const DIRT_RGB: [u8; 3] = [62, 52, 42];

/// Blends a smudge of [`DIRT_RGB`] into an image: `opacity` at `centre` (fractions of
/// width and height), falling as (1 - (d/r)^2)^2 to 0 at `radius` (fraction of width).
pub fn apply_dirt(img: &mut RgbImage, dirt: &Dirt) {
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let (cx, cy, r) = (dirt.centre[0] * w, dirt.centre[1] * h, dirt.radius * w);
    let y0 = (cy - r).floor().max(0.0) as u32;
    let y1 = ((cy + r).ceil().max(0.0) as u32).min(img.height());
    let x0 = (cx - r).floor().max(0.0) as u32;
    let x1 = ((cx + r).ceil().max(0.0) as u32).min(img.width());
    for y in y0..y1 {
        for x in x0..x1 {
            let d2 = ((f64::from(x) + 0.5 - cx).powi(2) + (f64::from(y) + 0.5 - cy).powi(2)) / (r * r);
            if d2 >= 1.0 {
                continue;
            }
            let a = dirt.opacity * (1.0 - d2).powi(2);
            let p = img.get_pixel_mut(x, y);
            for (c, m) in p.0.iter_mut().zip(DIRT_RGB) {
                *c = (f64::from(*c) * (1.0 - a) + f64::from(m) * a).round() as u8;
            }
        }
    }
}

/// Applies the faults frame by frame.
#[derive(Debug)]
pub struct FaultInjector {
    faults: Faults,
    jitter: Option<(ChaCha8Rng, Normal<f64>)>,
    last: Vec<Option<RgbImage>>,
    report: FaultReport,
}

impl FaultInjector {
    /// An injector for `faults`, its time-stamp noise seeded by `seed`.
    #[must_use]
    pub fn new(faults: &Faults, seed: u64) -> Self {
        let faults = &faults.scaled();
        let jitter = (faults.on(Only::Jitter) && faults.jitter.sd_s > 0.0)
            .then(|| Normal::new(0.0, faults.jitter.sd_s).ok().map(|n| (ChaCha8Rng::seed_from_u64(seed ^ 0x0717_7e40), n)))
            .flatten();
        let report = FaultReport { active: faults.active().into_iter().map(str::to_owned).collect(), ..FaultReport::default() };
        Self { faults: *faults, jitter, last: vec![None; 3], report }
    }

    /// The lighting of the frame at `t_s` (the failed LED off once it has failed).
    pub fn lighting<'a>(&mut self, base: &'a render::LightingParams, t_s: f64) -> Cow<'a, render::LightingParams> {
        let led = self.faults.led;
        match led.at_s {
            Some(at) if self.faults.on(Only::Led) && t_s >= at => {
                self.report.frames_led_failed += 1;
                let mut l = base.clone();
                if !l.failed_lights.contains(&led.light) {
                    l.failed_lights.push(led.light);
                }
                Cow::Owned(l)
            }
            _ => Cow::Borrowed(base),
        }
    }

    /// The camera mounts at `t_s` (the drifting one rotated about its x axis).
    pub fn mounts<'a>(&mut self, base: &'a [Affine3A], t_s: f64) -> Cow<'a, [Affine3A]> {
        let d = self.faults.drift;
        if !(self.faults.on(Only::Drift) && d.rate_rad_per_s > 0.0 && t_s > d.from_s) || d.camera >= base.len() {
            return Cow::Borrowed(base);
        }
        let angle = d.rate_rad_per_s * (t_s - d.from_s);
        self.report.drift_max_rad = self.report.drift_max_rad.max(angle);
        let mut m = base.to_vec();
        m[d.camera] = base[d.camera] * Affine3A::from_rotation_x(angle as f32);
        Cow::Owned(m)
    }

    /// The images the cameras deliver at `t_s`; `None` when one delivers nothing.
    pub fn images(&mut self, mut images: Vec<RgbImage>, t_s: f64) -> Option<Vec<RgbImage>> {
        let f = self.faults;
        for (i, img) in images.iter_mut().enumerate() {
            if f.on(Only::Dark) && f.dark.acts_on(i, t_s) {
                apply_gain(img, f.dark.gain);
                self.report.frames_dark += 1;
            }
            if f.on(Only::Overexposed) && f.overexposed.acts_on(i, t_s) {
                apply_gain(img, f.overexposed.gain);
                self.report.frames_overexposed += 1;
            }
            if f.on(Only::Dirt) && f.dirt.opacity > 0.0 && f.dirt.camera == i {
                apply_dirt(img, &f.dirt);
                self.report.frames_dirty += 1;
            }
            if f.on(Only::Frozen) && f.frozen.camera == i && f.frozen.covers(t_s) {
                if let Some(prev) = &self.last[i] {
                    img.clone_from(prev);
                }
                self.report.frames_frozen += 1;
            }
        }
        if f.on(Only::Frozen) && f.frozen.active() {
            for (slot, img) in self.last.iter_mut().zip(&images) {
                slot.clone_from(&Some(img.clone()));
            }
        }
        if f.on(Only::Dropout) && f.dropout.covers(t_s) && f.dropout.camera < images.len() {
            self.report.frames_without_image += 1;
            return None;
        }
        Some(images)
    }

    /// The time stamp the pipeline gets for the frame at `t_s`.
    pub fn stamp(&mut self, t_s: f64) -> f64 {
        match &mut self.jitter {
            Some((rng, n)) => {
                let e = n.sample(rng);
                self.report.frames_jittered += 1;
                self.report.jitter_max_abs_s = self.report.jitter_max_abs_s.max(e.abs());
                t_s + e
            }
            None => t_s,
        }
    }

    /// The report so far, for the closed loop's own counts.
    pub fn report_mut(&mut self) -> &mut FaultReport {
        &mut self.report
    }

    /// The report.
    #[must_use]
    pub fn report(&self) -> &FaultReport {
        &self.report
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn grey(v: u8) -> RgbImage {
        RgbImage::from_pixel(40, 30, image::Rgb([v, v, v]))
    }

    /// Gain acts in linear light: 0.5 on sRGB 188 (linear 0.503) gives linear 0.2515,
    /// sRGB 137; 6 on a mid grey clips at white; 1 changes nothing.
    #[test]
    fn gain_is_applied_in_linear_light_and_clips() {
        let mut a = grey(188);
        apply_gain(&mut a, 0.5);
        assert_eq!(a.get_pixel(0, 0).0, [137; 3]);
        let mut b = grey(128);
        apply_gain(&mut b, 6.0);
        assert_eq!(b.get_pixel(5, 5).0, [255; 3]);
        let mut c = grey(77);
        apply_gain(&mut c, 1.0);
        assert_eq!(c, grey(77));
    }

    /// The smudge is the mud colour blended by `opacity` at the centre and leaves pixels
    /// beyond `radius` untouched.
    #[test]
    fn dirt_blends_at_the_centre_and_stops_at_the_radius() {
        let mut img = grey(200);
        apply_dirt(&mut img, &Dirt { camera: 0, centre: [0.5, 0.5], radius: 0.25, opacity: 0.8 });
        let c = img.get_pixel(20, 15).0[0];
        let expected = (200.0 * 0.2 + f64::from(DIRT_RGB[0]) * 0.8) as i32;
        assert!((i32::from(c) - expected).abs() <= 2, "{c} vs {expected}");
        assert_eq!(img.get_pixel(0, 0).0, [200; 3]);
        assert_eq!(img.get_pixel(39, 29).0, [200; 3]);
    }

    /// Dropout withholds the frame inside its window only; frozen repeats the previous
    /// image; `only` selects one fault.
    #[test]
    fn windows_select_frames_and_only_selects_faults() {
        let faults = Faults {
            dropout: Window { camera: 1, from_s: 1.0, to_s: 2.0 },
            frozen: Window { camera: 2, from_s: 0.5, to_s: 3.0 },
            ..Faults::default()
        };
        let mut inj = FaultInjector::new(&faults, 1);
        assert!(inj.images(vec![grey(10), grey(10), grey(10)], 0.0).is_some());
        let frozen = inj.images(vec![grey(20), grey(20), grey(20)], 0.6).unwrap();
        assert_eq!(frozen[2], grey(10), "cam2 repeats its last image");
        assert_eq!(frozen[1], grey(20));
        assert!(inj.images(vec![grey(30); 3], 1.0).is_none());
        assert!(inj.images(vec![grey(30); 3], 1.99).is_none());
        assert!(inj.images(vec![grey(30); 3], 2.0).is_some());
        assert_eq!(inj.report().frames_without_image, 2);
        let mut only = FaultInjector::new(&Faults { only: Only::Frozen, ..faults }, 1);
        assert!(only.images(vec![grey(30); 3], 1.5).is_some(), "dropout is off when only frozen acts");
        assert_eq!(only.report().active, ["frozen"]);
    }

    /// The drifting mount turns by rate x elapsed time about the camera's x axis; the
    /// failed LED is off from its time on.
    #[test]
    fn drift_and_led_follow_time() {
        let faults = Faults {
            drift: Drift { camera: 0, rate_rad_per_s: 0.01, from_s: 1.0 },
            led: Led { light: 2, at_s: Some(2.0) },
            ..Faults::default()
        };
        let mut inj = FaultInjector::new(&faults, 1);
        let base = [Affine3A::IDENTITY; 3];
        assert_eq!(inj.mounts(&base, 0.5).as_ref(), &base);
        let m = inj.mounts(&base, 3.0);
        let angle = m[0].matrix3.y_axis.angle_between(glam::Vec3A::Y);
        assert!((f64::from(angle) - 0.02).abs() < 1e-6, "{angle}");
        let l = render::LightingParams::default();
        assert!(inj.lighting(&l, 1.9).failed_lights.is_empty());
        assert_eq!(inj.lighting(&l, 2.0).failed_lights, [2]);
    }
}
