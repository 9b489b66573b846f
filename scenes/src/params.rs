//! Bed parameters: serde structs whose defaults describe a nominal, in-lab-like bed.

use serde::{Deserialize, Serialize};

use crate::error::{SceneError, check};

/// Everything that shapes a bed. Scenario files deserialise straight into it
/// (`[bed]`, `[bed.soil]`, `[bed.spears]`, `[bed.weeds]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BedParams {
    /// Length of the planted row segment along x, metres. Crowns are planted on
    /// x in [`margin_m`, `length_m` - `margin_m`].
    pub length_m: f32,
    /// Width of the bed across y, metres (centred on y = 0).
    pub width_m: f32,
    /// Distance kept free of crowns at both ends of the row, metres.
    pub margin_m: f32,
    /// Soil modelled beyond each end of the row, metres: it must reach under the
    /// whole enclosure wherever the rig is (1.2 m either side of the camera bar).
    pub apron_m: f32,
    /// Soil relief and appearance.
    pub soil: SoilParams,
    /// Crowns and spears.
    pub spears: SpearParams,
    /// Weeds and debris.
    pub weeds: WeedParams,
}

impl Default for BedParams {
    fn default() -> Self {
        Self {
            length_m: 5.0,
            width_m: 1.0,
            margin_m: 0.2,
            apron_m: crate::bed::END_APRON_M,
            soil: SoilParams::default(),
            spears: SpearParams::default(),
            weeds: WeedParams::default(),
        }
    }
}

/// Soil: a heightfield plus a millimetre-scale albedo texture (grain, clods, stones, straw).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SoilParams {
    /// Heightfield grid spacing, metres. 40 mm resolves the ridge and the low-frequency
    /// relief at a triangle count a software rasteriser draws quickly; clods smaller
    /// than 1.5 grid steps live in the albedo texture only.
    pub grid_m: f32,
    /// Amplitude of the low-frequency fBm relief, metres (in-lab beds are raked flat).
    pub relief_amplitude_m: f32,
    /// Feature size of the relief, metres.
    pub relief_scale_m: f32,
    /// Drop of the bed edges below the bed centre (ridge profile), metres.
    pub ridge_drop_m: f32,
    /// Clods (soil lumps) per square metre.
    pub clods_per_m2: f32,
    /// Typical clod radius, metres.
    pub clod_radius_m: f32,
    /// Stones per square metre (drawn into the texture, slightly raised).
    pub stones_per_m2: f32,
    /// Straw-mulch pieces per square metre (texture only).
    pub straw_per_m2: f32,
    /// Mean soil albedo as linear RGB (dark brown loam by default).
    pub albedo_rgb: [f32; 3],
    /// Relative albedo variation of the grain (0 = uniform).
    pub albedo_variation: f32,
    /// Moisture in [0, 1]: darkens the soil (wet soil is about half as bright).
    pub moisture: f32,
}

impl Default for SoilParams {
    fn default() -> Self {
        Self {
            grid_m: 0.04,
            relief_amplitude_m: 0.004,
            relief_scale_m: 0.15,
            ridge_drop_m: 0.01,
            clods_per_m2: 60.0,
            clod_radius_m: 0.012,
            stones_per_m2: 25.0,
            straw_per_m2: 0.0,
            albedo_rgb: [0.13, 0.085, 0.055],
            albedo_variation: 0.35,
            moisture: 0.2,
        }
    }
}

/// Crowns along the row and the spears that emerge from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpearParams {
    /// Smallest crown spacing along the row, metres.
    pub crown_spacing_min_m: f32,
    /// Largest crown spacing along the row, metres.
    pub crown_spacing_max_m: f32,
    /// Standard deviation of the crowns' offset across the bed, metres.
    pub crown_offset_sd_m: f32,
    /// Mean number of spears per crown (Poisson, at least one).
    pub spears_per_crown: f32,
    /// Radius around the crown within which spears emerge, metres.
    pub cluster_radius_m: f32,
    /// Probability that a spear's height is drawn from the harvest window; the rest
    /// are uniform in [`height_min_m`, `height_max_m`] (just emerged to over-mature).
    pub ready_fraction: f32,
    /// Shortest spear, metres.
    pub height_min_m: f32,
    /// Tallest spear, metres.
    pub height_max_m: f32,
    /// Lower end of the harvest window (exclusive), metres.
    pub harvest_min_m: f32,
    /// Upper end of the harvest window (exclusive), metres.
    pub harvest_max_m: f32,
    /// Largest tilt from vertical that still counts as upright (harvestable), radians.
    pub upright_tolerance_rad: f32,
    /// Mean base diameter, metres (market grades 8-22 mm).
    pub diameter_mean_m: f32,
    /// Standard deviation of the base diameter, metres.
    pub diameter_sd_m: f32,
    /// Smallest base diameter, metres.
    pub diameter_min_m: f32,
    /// Largest base diameter, metres.
    pub diameter_max_m: f32,
    /// Tip radius as a fraction of the base radius.
    pub taper: f32,
    /// Standard deviation of the tilt of upright spears, radians (mostly < 10 deg).
    pub tilt_sd_rad: f32,
    /// Fraction of leaning spears (tilt 15-45 deg).
    pub leaning_fraction: f32,
    /// Fraction of fallen (horizontal) spears.
    pub fallen_fraction: f32,
    /// Largest centreline curvature, 1/m.
    pub curvature_max_per_m: f32,
    /// Probability of a purple tint at tip and base.
    pub purple_fraction: f32,
    /// Linear-RGB base colour of the spears.
    pub colour_rgb: [f32; 3],
}

impl Default for SpearParams {
    fn default() -> Self {
        Self {
            crown_spacing_min_m: 0.25,
            crown_spacing_max_m: 0.35,
            crown_offset_sd_m: 0.06,
            spears_per_crown: 1.6,
            cluster_radius_m: 0.05,
            ready_fraction: 0.4,
            height_min_m: 0.03,
            height_max_m: 0.35,
            harvest_min_m: 0.20,
            harvest_max_m: 0.25,
            upright_tolerance_rad: 15f32.to_radians(),
            diameter_mean_m: 0.013,
            diameter_sd_m: 0.003,
            diameter_min_m: 0.006,
            diameter_max_m: 0.020,
            taper: 0.75,
            tilt_sd_rad: 4f32.to_radians(),
            leaning_fraction: 0.05,
            fallen_fraction: 0.03,
            curvature_max_per_m: 0.6,
            purple_fraction: 0.2,
            colour_rgb: [0.10, 0.30, 0.04],
        }
    }
}

/// Weeds (small rosettes of leaves) and debris.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WeedParams {
    /// Weeds per square metre of bed.
    pub per_m2: f32,
    /// Largest weed radius, metres.
    pub radius_max_m: f32,
    /// Fern stubs (short cut stems) per square metre.
    pub stubs_per_m2: f32,
}

impl Default for WeedParams {
    fn default() -> Self {
        Self { per_m2: 0.0, radius_max_m: 0.04, stubs_per_m2: 0.0 }
    }
}

/// Reason for a value that must be positive.
const POSITIVE: &str = "must be > 0";
/// Reason for a fraction or a colour channel.
const FRACTION: &str = "must be in [0, 1]";

impl BedParams {
    /// Checks every value; the error names the offending key (`bed.…`).
    ///
    /// # Errors
    /// [`SceneError::OutOfRange`] for the first invalid value.
    pub fn validate(&self) -> Result<(), SceneError> {
        self.validate_extent()?;
        self.soil.validate()?;
        self.spears.validate()?;
        self.weeds.validate()?;
        self.validate_footprint()
    }

    /// The whole bed's memory estimate ([`crate::Footprint`]) against [`crate::MAX_BED_BYTES`]:
    /// the message names the part that takes the most and the key that drives it.
    fn validate_footprint(&self) -> Result<(), SceneError> {
        let f = crate::Footprint::of(self);
        let bytes = f.bytes();
        if bytes <= crate::MAX_BED_BYTES {
            return Ok(());
        }
        let (what, key, count) = f.largest();
        Err(SceneError::TooLarge {
            key: key.to_owned(),
            message: format!(
                "this bed ({} m x {} m) would hold {count:.2e} {what} and need about {} of memory; the limit is {} ({})",
                self.length_m,
                self.width_m,
                crate::human_bytes(bytes),
                crate::human_bytes(crate::MAX_BED_BYTES),
                if key == "bed.length_m" { "shorten bed.length_m".to_owned() } else { format!("shorten bed.length_m or change {key}") }
            ),
        })
    }

    /// The bed's length, width and crown-free margin.
    fn validate_extent(&self) -> Result<(), SceneError> {
        check(self.length_m > 0.0 && self.length_m <= 1000.0, "bed.length_m", self.length_m.into(), "must be in (0, 1000] m")?;
        check(self.apron_m >= 0.0 && self.apron_m <= 10.0, "bed.apron_m", self.apron_m.into(), "must be in [0, 10] m")?;
        check(
            self.width_m > 0.0 && self.width_m <= 1.4,
            "bed.width_m",
            self.width_m.into(),
            "must be in (0, 1.4] m (the enclosure's width)",
        )?;
        check(
            self.margin_m >= 0.0 && 2.0 * self.margin_m < self.length_m,
            "bed.margin_m",
            self.margin_m.into(),
            "must be >= 0 and leave room for crowns",
        )?;
        Ok(())
    }
}

impl SoilParams {
    /// Relief, clods, stones, straw and albedo (`bed.soil.…`).
    fn validate(&self) -> Result<(), SceneError> {
        check(self.grid_m >= 0.002 && self.grid_m <= 0.1, "bed.soil.grid_m", self.grid_m.into(), "must be in [0.002, 0.1] m")?;
        check(
            self.relief_amplitude_m >= 0.0 && self.relief_amplitude_m < 0.05,
            "bed.soil.relief_amplitude_m",
            self.relief_amplitude_m.into(),
            "must be in [0, 0.05) m",
        )?;
        check(
            self.relief_scale_m > 0.0 && self.relief_scale_m <= 100.0,
            "bed.soil.relief_scale_m",
            self.relief_scale_m.into(),
            "must be in (0, 100] m",
        )?;
        check(
            self.ridge_drop_m >= 0.0 && self.ridge_drop_m < 0.1,
            "bed.soil.ridge_drop_m",
            self.ridge_drop_m.into(),
            "must be in [0, 0.1) m",
        )?;
        check(
            (0.0..=2000.0).contains(&self.clods_per_m2),
            "bed.soil.clods_per_m2",
            self.clods_per_m2.into(),
            "must be in [0, 2000] per m^2",
        )?;
        check(
            self.clod_radius_m > 0.0 && self.clod_radius_m < 0.1,
            "bed.soil.clod_radius_m",
            self.clod_radius_m.into(),
            "must be in (0, 0.1) m",
        )?;
        check(
            (0.0..=10000.0).contains(&self.stones_per_m2),
            "bed.soil.stones_per_m2",
            self.stones_per_m2.into(),
            "must be in [0, 10000] per m^2",
        )?;
        check(
            (0.0..=5000.0).contains(&self.straw_per_m2),
            "bed.soil.straw_per_m2",
            self.straw_per_m2.into(),
            "must be in [0, 5000] per m^2",
        )?;
        for (i, c) in self.albedo_rgb.iter().enumerate() {
            check((0.0..=1.0).contains(c), &format!("bed.soil.albedo_rgb[{i}]"), (*c).into(), FRACTION)?;
        }
        check((0.0..=1.0).contains(&self.albedo_variation), "bed.soil.albedo_variation", self.albedo_variation.into(), FRACTION)?;
        check((0.0..=1.0).contains(&self.moisture), "bed.soil.moisture", self.moisture.into(), FRACTION)?;
        Ok(())
    }
}

impl SpearParams {
    /// Crowns, heights, diameters, poses and colours of the spears (`bed.spears.…`).
    fn validate(&self) -> Result<(), SceneError> {
        check(
            self.crown_spacing_min_m >= 0.01,
            "bed.spears.crown_spacing_min_m",
            self.crown_spacing_min_m.into(),
            "must be >= 0.01 m (crowns stand at least a centimetre apart)",
        )?;
        check(
            self.crown_spacing_max_m >= self.crown_spacing_min_m && self.crown_spacing_max_m <= 10.0,
            "bed.spears.crown_spacing_max_m",
            self.crown_spacing_max_m.into(),
            "must be in [crown_spacing_min_m, 10] m",
        )?;
        check(
            (0.0..=1.0).contains(&self.crown_offset_sd_m),
            "bed.spears.crown_offset_sd_m",
            self.crown_offset_sd_m.into(),
            "must be in [0, 1] m",
        )?;
        check(
            self.spears_per_crown >= 0.0 && self.spears_per_crown <= 20.0,
            "bed.spears.spears_per_crown",
            self.spears_per_crown.into(),
            "must be in [0, 20]",
        )?;
        check(
            (0.0..=0.5).contains(&self.cluster_radius_m),
            "bed.spears.cluster_radius_m",
            self.cluster_radius_m.into(),
            "must be in [0, 0.5] m",
        )?;
        check((0.0..=1.0).contains(&self.ready_fraction), "bed.spears.ready_fraction", self.ready_fraction.into(), FRACTION)?;
        check(self.height_min_m > 0.0, "bed.spears.height_min_m", self.height_min_m.into(), POSITIVE)?;
        check(
            self.height_max_m >= self.height_min_m && self.height_max_m < 1.0,
            "bed.spears.height_max_m",
            self.height_max_m.into(),
            "must be >= height_min_m and < 1 m",
        )?;
        check(self.harvest_min_m > 0.0, "bed.spears.harvest_min_m", self.harvest_min_m.into(), POSITIVE)?;
        check(
            self.harvest_max_m > self.harvest_min_m && self.harvest_max_m <= 1.0,
            "bed.spears.harvest_max_m",
            self.harvest_max_m.into(),
            "must be in (harvest_min_m, 1] m",
        )?;
        check(
            self.upright_tolerance_rad >= 0.0 && self.upright_tolerance_rad < 1.6,
            "bed.spears.upright_tolerance_rad",
            self.upright_tolerance_rad.into(),
            "must be in [0, pi/2]",
        )?;
        check(self.diameter_min_m > 0.0, "bed.spears.diameter_min_m", self.diameter_min_m.into(), POSITIVE)?;
        check(
            self.diameter_max_m >= self.diameter_min_m && self.diameter_max_m < 0.1,
            "bed.spears.diameter_max_m",
            self.diameter_max_m.into(),
            "must be >= diameter_min_m and < 0.1 m",
        )?;
        check(
            self.diameter_mean_m > 0.0 && self.diameter_mean_m < 0.1,
            "bed.spears.diameter_mean_m",
            self.diameter_mean_m.into(),
            "must be in (0, 0.1) m",
        )?;
        check((0.0..=0.05).contains(&self.diameter_sd_m), "bed.spears.diameter_sd_m", self.diameter_sd_m.into(), "must be in [0, 0.05] m")?;
        check(self.taper > 0.0 && self.taper <= 1.0, "bed.spears.taper", self.taper.into(), "must be in (0, 1]")?;
        check((0.0..=1.6).contains(&self.tilt_sd_rad), "bed.spears.tilt_sd_rad", self.tilt_sd_rad.into(), "must be in [0, 1.6] rad")?;
        check((0.0..=1.0).contains(&self.leaning_fraction), "bed.spears.leaning_fraction", self.leaning_fraction.into(), FRACTION)?;
        check(
            (0.0..=1.0).contains(&self.fallen_fraction) && self.fallen_fraction + self.leaning_fraction <= 1.0,
            "bed.spears.fallen_fraction",
            self.fallen_fraction.into(),
            "must be in [0, 1 - leaning_fraction]",
        )?;
        check(
            self.curvature_max_per_m >= 0.0 && self.curvature_max_per_m < 5.0,
            "bed.spears.curvature_max_per_m",
            self.curvature_max_per_m.into(),
            "must be in [0, 5) 1/m",
        )?;
        check((0.0..=1.0).contains(&self.purple_fraction), "bed.spears.purple_fraction", self.purple_fraction.into(), FRACTION)?;
        for (i, c) in self.colour_rgb.iter().enumerate() {
            check((0.0..=1.0).contains(c), &format!("bed.spears.colour_rgb[{i}]"), (*c).into(), FRACTION)?;
        }
        Ok(())
    }
}

impl WeedParams {
    /// Weeds and fern stubs (`bed.weeds.…`).
    fn validate(&self) -> Result<(), SceneError> {
        check((0.0..=200.0).contains(&self.per_m2), "bed.weeds.per_m2", self.per_m2.into(), "must be in [0, 200] per m^2")?;
        check(
            self.radius_max_m > 0.0 && self.radius_max_m < 0.3,
            "bed.weeds.radius_max_m",
            self.radius_max_m.into(),
            "must be in (0, 0.3) m",
        )?;
        check(
            (0.0..=500.0).contains(&self.stubs_per_m2),
            "bed.weeds.stubs_per_m2",
            self.stubs_per_m2.into(),
            "must be in [0, 500] per m^2",
        )?;
        Ok(())
    }
}
