//! The one configuration struct of the pipeline, [`PipelineConfig`], and its parts.
//!
//! Every threshold of thesis §4.1.2–4.1.3 (Algorithm 2) lives here; these are what users
//! tune. All structs deserialise with `deny_unknown_fields`, so a misspelt key in a
//! `pipeline.toml` or scenario file is an error naming the key. Each default says why
//! it was chosen. Units are in the field names (`_m`, `_px`, `_m2`, ...).

use serde::{Deserialize, Serialize};

/// All thresholds of the per-timestep pipeline (docs/design.md §5.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Stage 1: colour → probability map.
    pub probability: ProbabilityConfig,
    /// Stage 2: the ground grid the maps are warped onto.
    pub ground: GroundConfig,
    /// Stage 3: blobs, lines and hypotheses.
    pub hypotheses: HypothesisConfig,
    /// Stage 4: ground motion from optical flow.
    pub flow: FlowConfig,
    /// Stage 4: Kalman tracking.
    pub tracking: TrackingConfig,
    /// Stage 5: harvest decision.
    pub decision: DecisionConfig,
}

/// Stage 1 parameters (thesis §4.1.2.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProbabilityConfig {
    /// Gamma applied to each YCbCr channel in [0, 1] as `v^(1/gamma)`; 1.5 is the thesis value.
    pub gamma: f64,
    /// Index of the principal axis used as the map (0 = largest variance). The thesis
    /// uses the second axis (1): the first follows brightness, the second plant colour.
    pub principal_axis: usize,
    /// Stride (px, both directions) of the pixel sample the PCA is fitted on. 8 gives
    /// ~50 k samples at 2048x1536: the 3x3 covariance is then stable to well under 1 %.
    pub pca_sample_stride_px: usize,
    /// A typical plant colour (sRGB). Orients the PCA sign (green scores high) and maps
    /// to probability 1. Measured on young spears under the enclosure lights.
    pub plant_reference_rgb: [u8; 3],
    /// Where the probability map is 0: the image's median colour along the axis is
    /// used (soil covers most of every view); this is the fallback reference colour
    /// when the median is degenerate (as green as the plant reference).
    pub soil_reference_rgb: [u8; 3],
    /// A purple-tinted bract head's colour (sRGB) under the enclosure lights: it maps to
    /// 1 on the head map (`ColourModel::fit_with_head`), which the toe-end walk reads
    /// when `hypotheses.toe_end_head_threshold` is below 1. Measured on the rendered
    /// heads of tinted spears (Cb above the soil's, Cr near it: on the plant axis they
    /// sit with the soil).
    pub head_reference_rgb: [u8; 3],
}

impl Default for ProbabilityConfig {
    fn default() -> Self {
        Self {
            gamma: 1.5,
            principal_axis: 1,
            pca_sample_stride_px: 8,
            plant_reference_rgb: [70, 140, 50],
            soil_reference_rgb: [110, 85, 60],
            head_reference_rgb: [100, 80, 80],
        }
    }
}

/// Stage 2 parameters: the region of interest on the ground plane (rig frame, metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundConfig {
    /// Near edge of the region along travel (m). 0.25 m keeps the camera feet
    /// (x = 0) outside it: a spear under a foot casts no toe there.
    pub x_min_m: f64,
    /// Far edge along travel (m); 0.85 m keeps 0.3 m toes inside the cameras' views.
    pub x_max_m: f64,
    /// Right edge across the bed (m); -0.5 m is the half width of a 1 m bed.
    pub y_min_m: f64,
    /// Left edge across the bed (m).
    pub y_max_m: f64,
    /// Ground grid resolution (m per px); 1 mm as in the thesis (figure 4.6).
    pub m_per_px: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self { x_min_m: 0.25, x_max_m: 0.85, y_min_m: -0.5, y_max_m: 0.5, m_per_px: 0.001 }
    }
}

/// Stage 3 parameters (thesis §4.1.2.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HypothesisConfig {
    /// Probability threshold in [0, 1] for a plant pixel (soil maps to 0, the plant
    /// reference to 1). 0.3 rather than halfway: bract heads (darker, purple-tinted)
    /// score 0.3–0.5, and losing them shortens the toes; on the rendered default
    /// scenario 0.5 cut heights by 15–30 mm, while soil and stones stay below 0.2.
    pub probability_threshold: f64,
    /// Length (px) of the line structuring element of the closing, oriented per camera
    /// along the toe direction at the region's centre. 9 px bridges the gaps left by
    /// bract scales and soil occlusion without merging neighbouring spears (>= 15 mm apart).
    pub closing_length_px: u32,
    /// Blobs below this area (px = mm^2) are clutter: a 6 mm spear 0.05 m tall casts ~300.
    pub min_blob_area_px: u32,
    /// Blobs below this eccentricity are not line-like (a toe of 6x more length than
    /// width has e ≈ 0.99; soil clods and weeds' leaves are rounder).
    pub min_eccentricity: f64,
    /// Bin width (rad) of the bearing histogram that splits a blob into toes (bearings
    /// of its pixels seen from the camera's ground foot: toes are rays from the foot, so
    /// touching toes of neighbouring spears separate). 0.004 rad is ~2 mm at 0.5 m, twice
    /// the grid pitch; 0 disables the split.
    pub split_gap_rad: f64,
    /// Typical toe area mu_A (px) in the score S; a 13 mm spear of 0.22 m at mid-range.
    pub typical_blob_area_px: f64,
    /// Acceptance: mean blob score S below this (thesis: 0.6).
    pub max_mean_score: f64,
    /// Typical toe length mu_l (m) of the t-test (thesis §4.1.2.3).
    pub typical_toe_length_m: f64,
    /// Spread sigma_l (m) of toe lengths of the t-test; wide so that spears of any
    /// height 0.08–0.35 m are tracked (the window is applied by the decision stage).
    pub toe_length_sigma_m: f64,
    /// Acceptance: t = |(l_bar - mu_l) / (sigma_l / sqrt 3)| below this (thesis: 1).
    pub max_t: f64,
    /// Acceptance: the Frobenius norm of Sigma_h (m^2) below this; (10 mm)^2.
    pub max_covariance_norm_m2: f64,
    /// Floor added to Sigma_h on its diagonal (m^2): ideal lines intersect in a point
    /// and give a zero ellipse; (1 mm)^2 is the ground grid's resolution.
    pub min_position_variance_m2: f64,
    /// Fewest untruncated toes a hypothesis needs for a height: a single toe's height
    /// cannot be checked against another view, and a toe merged with a neighbour's
    /// gives a wild value.
    pub min_height_toes: usize,
    /// Acceptance: largest deviation (m) of a toe's height h_i from their mean.
    pub max_height_spread_m: f64,
    /// Floor of the height measurement variance Sigma_l (m^2); (5 mm)^2.
    pub min_height_variance_m2: f64,
    /// A triple is only formed when the triangle's longest side is below this (m).
    pub max_triangle_side_m: f64,
    /// Drop blobs that touch the grid border. When false (default) such a blob still
    /// gives a line through the base (the position) but no toe length (height): toes of
    /// spears near the bed's sides reach past the grid.
    pub reject_truncated_blobs: bool,
    /// Hypotheses whose means lie closer than this (m) are one spear: the best is kept.
    pub min_separation_m: f64,
    /// How many of its three blobs a hypothesis may share with better accepted ones
    /// (0: each blob serves one hypothesis). Neighbouring spears standing on nearly one
    /// ray from a camera merge into one blob in that view; with the near-base refit
    /// each still gets its own base from the other two views, so 1 lets both be found,
    /// while ghosts built from two real spears' blobs still share two and are dropped.
    pub max_shared_blobs: usize,
    /// A blob serving two accepted hypotheses gives its height (its far end) to the
    /// one whose toe line at the base passes nearest the far end, if within this
    /// distance (m); the others use it for the position only. 0: a shared blob gives no
    /// height (docs/design.md §5.2.3). Off: `sweeps/tune.toml` found that it gains
    /// recall on the tuning and held-out seeds at a precision under the defaults'.
    pub shared_toe_max_offset_m: f64,
    /// Toe length from the blob's far end (its extent along the line from mu_h) instead
    /// of eq. 4.3's twice the centroid distance. Eq. 4.3 assumes the centroid is mid-toe;
    /// real toes are not uniform (the stem tapers, the head closes to a point, the
    /// projection widens with height), so the centroid moves and heights are biased by
    /// 10–30 mm; the far end is the image of the tip itself. Default true (measured on
    /// the rendered default scenario at threshold 0.3: recall 73 -> 91 %); false gives
    /// the thesis's eq. 4.3.
    pub toe_length_from_extent: bool,
    /// Height from the tip triangulated from the toes' far ends (rays from each camera
    /// centre through its toe's far end) instead of the mean of h_i = l_i z_i / (d_i + l_i),
    /// which assumes a vertical spear: a 7-degree lean moves the tip 3 cm sideways and
    /// biases h_i by up to ~2 cm. The agreement test then bounds the rays' largest
    /// distance from the tip by `max_height_spread_m`.
    pub triangulate_tip: bool,
    /// Upper bound on blobs per camera considered for triples (largest first); bounds
    /// the cubic cost of triple enumeration on cluttered views.
    pub max_blobs_per_camera: usize,
    /// Length (m) of the toe beyond the base whose pixels the lines are refit to before
    /// the triple is evaluated (`hypotheses::refine_base`); 0 disables the refit. A toe
    /// point at distance l beyond the base is the image of height h = l z / (d + l) on
    /// the spear: 0.05 m is its lowest ~5 cm, where a bent spear (up to ~0.6 /m on the
    /// rendered beds) is still straight and neighbouring spears' toes have not yet met.
    pub base_refine_length_m: f64,
    /// Half width (m) of the corridor about each line of the pixels used by the refit:
    /// a 13 mm spear's half width plus a little of the initial estimate's error.
    pub base_refine_halfwidth_m: f64,
    /// How far (m) before the current base estimate, towards the camera, pixels count
    /// for the refit.
    pub base_refine_back_m: f64,
    /// With the refit enabled, a triple is formed when its whole-toe triangle's longest
    /// side is below this (m), and kept when the refit triangle's is below
    /// `max_triangle_side_m`: a toe merged with a neighbour's gives a whole-toe line
    /// 10-20 mm off the base, which the refit corrects.
    pub max_unrefined_triangle_side_m: f64,
    /// Refit passes (each re-centres the corridor on the new intersection).
    pub base_refine_iterations: usize,
    /// Fewest pixels a toe's near-base part needs for its refit (else its whole-toe
    /// line is kept).
    pub base_refine_min_px: usize,
    /// Hysteresis on the toe's far end (`hypotheses::toe_end_extension`): beyond the
    /// blob's far end, the toe goes on along its line while the probability ground image
    /// is at least this in [0, 1] within `toe_end_halfwidth_m` of the line (gaps up to
    /// `toe_end_max_gap_m` bridged, at most `toe_end_max_m`). A purple-tinted head
    /// scores 0.15–0.27 where a green stem scores above 0.3, so without it the toe
    /// ends below the head and the height comes out 20–50 mm short. At or above
    /// `probability_threshold` (e.g. 1), off: the thesis's toe is the thresholded blob.
    /// Default 0.08 with the head cue at 0.35, chosen by `sweeps/tune.toml` (the first
    /// tune, without the head cue, chose 0.05: height RMSE 8.7 → 4.6 mm, recall 83 → 88 %
    /// on its held-out seeds; docs/perception.md has both).
    pub toe_end_threshold: f64,
    /// Half width (m) of the corridor about the toe's line that the hysteresis samples.
    pub toe_end_halfwidth_m: f64,
    /// The toe-end walk's second cue: a step is on too when the head map
    /// (`probability.head_reference_rgb`) is at least this in [0, 1] within the
    /// corridor. A strongly tinted head is darker and bluer than the stem and scores 0
    /// on the probability map, so the walk on it alone stops below the head. At 1, off
    /// (and the pipeline fits no head models). Default 0.35, chosen by `sweeps/tune.toml`
    /// with `toe_end_threshold` 0.08: on its held-out seeds 300–314, height RMSE 6.7 →
    /// 4.6 mm and precision 92.6 → 94.4 % against the walk on the probability alone
    /// (docs/perception.md). Soil scores under 0.4 on it almost everywhere, and the walk
    /// follows only what continues the toe's line.
    pub toe_end_head_threshold: f64,
    /// Longest run (m) below `toe_end_threshold` that the hysteresis bridges.
    pub toe_end_max_gap_m: f64,
    /// Longest extension (m) of a toe by the hysteresis.
    pub toe_end_max_m: f64,
    /// Accept a triple with fewer than `min_height_toes` toes that give a height (the
    /// others cut by the grid border, or shared with a neighbour's hypothesis) for its
    /// position alone, when it passes the other tests (orientation, score, on a blob,
    /// covariance; the toe-length and height tests need toes): in a crown, a spear's
    /// toes merge with its neighbours' in most views, and without its position-only
    /// detections its track never gathers `min_track_length` associations. The track's
    /// height comes from its other detections; a track without any is not decided.
    pub accept_position_only: bool,
}

impl HypothesisConfig {
    /// Whether the toe-end walk reads the head cue (`toe_end_head_threshold` below 1):
    /// the pipeline fits head models only then (or when it keeps head ground images).
    #[must_use]
    pub fn uses_head_map(&self) -> bool {
        self.toe_end_head_threshold < 1.0
    }
}

impl Default for HypothesisConfig {
    fn default() -> Self {
        Self {
            probability_threshold: 0.3,
            closing_length_px: 9,
            min_blob_area_px: 150,
            min_eccentricity: 0.9,
            split_gap_rad: 0.004,
            typical_blob_area_px: 3000.0,
            max_mean_score: 0.6,
            typical_toe_length_m: 0.2,
            toe_length_sigma_m: 0.35,
            max_t: 1.0,
            max_covariance_norm_m2: 1.0e-4,
            min_position_variance_m2: 1.0e-6,
            min_height_toes: 2,
            max_height_spread_m: 0.03,
            min_height_variance_m2: 2.5e-5,
            max_triangle_side_m: 0.02,
            reject_truncated_blobs: false,
            min_separation_m: 0.01,
            max_shared_blobs: 1,
            shared_toe_max_offset_m: 0.0,
            toe_length_from_extent: true,
            triangulate_tip: true,
            max_blobs_per_camera: 64,
            base_refine_length_m: 0.05,
            base_refine_halfwidth_m: 0.008,
            base_refine_back_m: 0.002,
            max_unrefined_triangle_side_m: 0.04,
            base_refine_iterations: 4,
            base_refine_min_px: 60,
            toe_end_threshold: 0.08,
            toe_end_head_threshold: 0.35,
            toe_end_halfwidth_m: 0.003,
            toe_end_max_gap_m: 0.003,
            toe_end_max_m: 0.15,
            accept_position_only: false,
        }
    }
}

/// Stage 4 parameters: ground motion U_k from pyramidal Lucas–Kanade.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowConfig {
    /// Resolution (m per px) of the luminance ground image the flow runs on; 2 mm
    /// quarters the cost and still resolves 0.1 mm (LK is good to ~0.05 px).
    pub m_per_px: f64,
    /// Feature points in a regular grid: columns x rows.
    pub grid_cols: usize,
    /// See `grid_cols`.
    pub grid_rows: usize,
    /// Pyramid levels above the base (kornia `max_level`); 3 covers 60 px motions.
    pub pyramid_levels: usize,
    /// Minimum eigenvalue of the LK structure tensor per window pixel (intensities in
    /// [0, 1]); kornia's default 1e-4 rejects soil texture at the coarse pyramid levels,
    /// where fine clods blur out; 1e-6 still rejects flat (saturated or black) regions.
    pub min_eigen_threshold: f64,
    /// Fewer tracked points than this: the motion is not measured this step.
    pub min_tracked_points: usize,
    /// Floor of each motion variance (m^2) added to Q; (1 mm)^2 per step keeps
    /// unconfirmed tracks' covariance growing so that they are pruned.
    pub min_motion_variance_m2: f64,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            m_per_px: 0.002,
            grid_cols: 8,
            grid_rows: 5,
            pyramid_levels: 3,
            min_eigen_threshold: 1.0e-6,
            min_tracked_points: 6,
            min_motion_variance_m2: 1.0e-6,
        }
    }
}

/// Stage 4 parameters: the Kalman tracker (thesis §4.1.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingConfig {
    /// Process noise of the height state per step (m^2); spears do not grow within a
    /// pass, so this only absorbs modelling error: (2 mm)^2.
    pub height_process_variance_m2: f64,
    /// Gate on the squared Mahalanobis distance of the position innovation (2 dof);
    /// 13.8 is the chi-square 99.9 % quantile.
    pub gate_mahalanobis_sq: f64,
    /// Prune a track in view when its position standard deviation (largest axis) exceeds this (m).
    pub max_position_sigma_m: f64,
    /// Track length m_h (associated detections) before a track is valid (thesis: 3).
    pub min_track_length: u32,
    /// Tracks whose predicted x falls below this (m, rig frame) are dropped: past the
    /// robot's workspace behind the bar.
    pub forget_x_m: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            height_process_variance_m2: 4.0e-6,
            gate_mahalanobis_sq: 13.8,
            max_position_sigma_m: 0.006,
            min_track_length: 3,
            forget_x_m: -1.5,
        }
    }
}

/// Stage 5 parameters: the harvest decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionConfig {
    /// Harvest window, lower bound (m, exclusive): 0.20 m (thesis Algorithm 2).
    pub min_height_m: f64,
    /// Harvest window, upper bound (m, exclusive): 0.25 m.
    pub max_height_m: f64,
    /// Cut point height above the ground plane (m): 2 cm (thesis §4.1.3).
    pub cut_height_m: f64,
    /// Decide when a valid track leaves the region of interest (using every detection
    /// of the pass) instead of as soon as it is valid.
    pub decide_on_exit: bool,
    /// The height's uncertainty against the window's edges: a valid track in view is
    /// decided only once its height l ± k σ_l (σ_l from the track's covariance) lies
    /// wholly inside the window; a track whose interval straddles an edge waits for more
    /// detections and is decided on its point estimate when it leaves the region of
    /// interest. 0: decided at validity on the point estimate (thesis Algorithm 2).
    /// Larger k trades later decisions (less time for the robot) for fewer wrong ones at
    /// the edges.
    pub edge_sigma_k: f64,
    /// Largest tilt from the vertical (rad) of a target: a track whose mean lean (the
    /// associated hypotheses' triangulated tips) over its height says more is not
    /// harvested (a leaning spear is not cut straight). π/2 or more: off. Default 0.35
    /// (20°, above the 15° a harvestable spear may lean), chosen by `sweeps/tune.toml`:
    /// it removes false targets on leaning spears and no matched one.
    pub max_tilt_rad: f64,
}

impl Default for DecisionConfig {
    fn default() -> Self {
        Self { min_height_m: 0.20, max_height_m: 0.25, cut_height_m: 0.02, decide_on_exit: false, edge_sigma_k: 0.0, max_tilt_rad: 0.35 }
    }
}

/// A configuration value out of its range; `key` is the dotted path within the
/// configuration (`hypotheses.probability_threshold`), which a scenario file nests
/// under `pipeline.`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid value for `{key}`: {value} ({reason})")]
pub struct ConfigError {
    /// Dotted key of the value.
    pub key: String,
    /// The value as given.
    pub value: String,
    /// The valid range.
    pub reason: String,
}

/// The most ground-grid pixels a configuration may ask for (the probability maps of the
/// three cameras are warped onto it every step): 25 million, e.g. 5 m x 5 m at 1 mm.
pub const MAX_GROUND_PIXELS: f64 = 2.5e7;

/// A closed or half-open interval for [`PipelineConfig::validate`].
#[derive(Clone, Copy)]
enum Bound {
    /// `[lo, hi]`.
    Closed(f64, f64),
    /// `(lo, hi]`.
    AboveTo(f64, f64),
}

impl Bound {
    fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Bound::Closed(lo, hi) => (lo..=hi).contains(&v),
                Bound::AboveTo(lo, hi) => v > lo && v <= hi,
            }
    }

    fn describe(self) -> String {
        match self {
            Bound::Closed(lo, hi) => format!("must be in [{lo}, {hi}]"),
            Bound::AboveTo(lo, hi) => format!("must be in ({lo}, {hi}]"),
        }
    }
}

impl PipelineConfig {
    /// Checks every value against its documented range (units as in the field names).
    /// The ranges are wide, so that every sensible setting passes; their point is that a
    /// mistake (a threshold of 7, a NaN, a 1 µm grid) is refused before anything runs.
    ///
    /// # Errors
    /// [`ConfigError`] for the first value out of its range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use Bound::{AboveTo, Closed};
        let (p, g, h, f, t, d) = (&self.probability, &self.ground, &self.hypotheses, &self.flow, &self.tracking, &self.decision);
        let n = |v: usize| v as f64;
        let checks: [(&str, f64, Bound); 52] = [
            ("probability.gamma", p.gamma, AboveTo(0.0, 10.0)),
            ("probability.principal_axis", n(p.principal_axis), Closed(0.0, 2.0)),
            ("probability.pca_sample_stride_px", n(p.pca_sample_stride_px), Closed(1.0, 256.0)),
            ("ground.x_min_m", g.x_min_m, Closed(-3.0, 3.0)),
            ("ground.x_max_m", g.x_max_m, AboveTo(g.x_min_m, 3.0)),
            ("ground.y_min_m", g.y_min_m, Closed(-3.0, 3.0)),
            ("ground.y_max_m", g.y_max_m, AboveTo(g.y_min_m, 3.0)),
            ("ground.m_per_px", g.m_per_px, Closed(1e-4, 0.02)),
            ("hypotheses.probability_threshold", h.probability_threshold, Closed(0.0, 1.0)),
            ("hypotheses.closing_length_px", f64::from(h.closing_length_px), Closed(1.0, 201.0)),
            ("hypotheses.min_blob_area_px", f64::from(h.min_blob_area_px), Closed(0.0, 1e7)),
            ("hypotheses.min_eccentricity", h.min_eccentricity, Closed(0.0, 1.0)),
            ("hypotheses.split_gap_rad", h.split_gap_rad, Closed(0.0, 0.5)),
            ("hypotheses.typical_blob_area_px", h.typical_blob_area_px, AboveTo(0.0, 1e7)),
            ("hypotheses.max_mean_score", h.max_mean_score, AboveTo(0.0, 100.0)),
            ("hypotheses.typical_toe_length_m", h.typical_toe_length_m, AboveTo(0.0, 2.0)),
            ("hypotheses.toe_length_sigma_m", h.toe_length_sigma_m, AboveTo(0.0, 10.0)),
            ("hypotheses.max_t", h.max_t, AboveTo(0.0, 1e3)),
            ("hypotheses.max_covariance_norm_m2", h.max_covariance_norm_m2, AboveTo(0.0, 1.0)),
            ("hypotheses.min_position_variance_m2", h.min_position_variance_m2, Closed(0.0, 1e-2)),
            ("hypotheses.min_height_toes", n(h.min_height_toes), Closed(1.0, 3.0)),
            ("hypotheses.max_height_spread_m", h.max_height_spread_m, AboveTo(0.0, 1.0)),
            ("hypotheses.min_height_variance_m2", h.min_height_variance_m2, Closed(0.0, 1e-2)),
            ("hypotheses.max_triangle_side_m", h.max_triangle_side_m, AboveTo(0.0, 1.0)),
            ("hypotheses.min_separation_m", h.min_separation_m, Closed(0.0, 1.0)),
            ("hypotheses.max_shared_blobs", n(h.max_shared_blobs), Closed(0.0, 3.0)),
            ("hypotheses.shared_toe_max_offset_m", h.shared_toe_max_offset_m, Closed(0.0, 0.1)),
            ("hypotheses.max_blobs_per_camera", n(h.max_blobs_per_camera), Closed(1.0, 10_000.0)),
            ("hypotheses.base_refine_length_m", h.base_refine_length_m, Closed(0.0, 0.5)),
            ("hypotheses.base_refine_halfwidth_m", h.base_refine_halfwidth_m, Closed(0.0, 0.1)),
            ("hypotheses.base_refine_back_m", h.base_refine_back_m, Closed(0.0, 0.1)),
            ("hypotheses.max_unrefined_triangle_side_m", h.max_unrefined_triangle_side_m, AboveTo(0.0, 1.0)),
            ("hypotheses.base_refine_iterations", n(h.base_refine_iterations), Closed(0.0, 100.0)),
            ("hypotheses.base_refine_min_px", n(h.base_refine_min_px), Closed(0.0, 1e6)),
            ("hypotheses.toe_end_threshold", h.toe_end_threshold, Closed(0.0, 1.0)),
            ("hypotheses.toe_end_head_threshold", h.toe_end_head_threshold, Closed(0.0, 1.0)),
            ("hypotheses.toe_end_halfwidth_m", h.toe_end_halfwidth_m, Closed(0.0, 0.05)),
            ("hypotheses.toe_end_max_gap_m", h.toe_end_max_gap_m, Closed(0.0, 0.05)),
            ("hypotheses.toe_end_max_m", h.toe_end_max_m, Closed(0.0, 1.0)),
            ("flow.m_per_px", f.m_per_px, Closed(5e-4, 0.02)),
            ("flow.grid_cols", n(f.grid_cols), Closed(1.0, 100.0)),
            ("flow.grid_rows", n(f.grid_rows), Closed(1.0, 100.0)),
            ("flow.pyramid_levels", n(f.pyramid_levels), Closed(0.0, 8.0)),
            ("flow.min_eigen_threshold", f.min_eigen_threshold, Closed(0.0, 1.0)),
            ("flow.min_tracked_points", n(f.min_tracked_points), Closed(1.0, n(f.grid_cols.saturating_mul(f.grid_rows)).max(1.0))),
            ("flow.min_motion_variance_m2", f.min_motion_variance_m2, Closed(0.0, 1e-2)),
            ("tracking.height_process_variance_m2", t.height_process_variance_m2, Closed(0.0, 1e-2)),
            ("tracking.gate_mahalanobis_sq", t.gate_mahalanobis_sq, AboveTo(0.0, 1e4)),
            ("tracking.max_position_sigma_m", t.max_position_sigma_m, AboveTo(0.0, 1.0)),
            ("tracking.min_track_length", f64::from(t.min_track_length), Closed(1.0, 1000.0)),
            ("tracking.forget_x_m", t.forget_x_m, Closed(-10.0, 3.0)),
            ("decision.min_height_m", d.min_height_m, Closed(0.0, 1.0)),
        ];
        for (key, value, bound) in checks {
            if !bound.holds(value) {
                return Err(ConfigError { key: key.into(), value: value.to_string(), reason: bound.describe() });
            }
        }
        for (key, value, bound) in [
            ("decision.max_height_m", d.max_height_m, AboveTo(d.min_height_m, 1.0)),
            ("decision.cut_height_m", d.cut_height_m, AboveTo(0.0, 0.2)),
            ("decision.edge_sigma_k", d.edge_sigma_k, Closed(0.0, 10.0)),
            ("decision.max_tilt_rad", d.max_tilt_rad, AboveTo(0.0, 4.0)),
        ] {
            if !bound.holds(value) {
                return Err(ConfigError { key: key.into(), value: value.to_string(), reason: bound.describe() });
            }
        }
        let pixels = |m_per_px: f64| ((g.x_max_m - g.x_min_m) / m_per_px).ceil() * ((g.y_max_m - g.y_min_m) / m_per_px).ceil();
        for (key, m_per_px) in [("ground.m_per_px", g.m_per_px), ("flow.m_per_px", f.m_per_px)] {
            let px = pixels(m_per_px);
            if px > MAX_GROUND_PIXELS {
                return Err(ConfigError {
                    key: key.into(),
                    value: m_per_px.to_string(),
                    reason: format!(
                        "the region {:.2} m x {:.2} m would be a grid of {px:.3e} pixels, about {:.1} GB per map; the limit is {MAX_GROUND_PIXELS:.1e} pixels: coarsen {key} or shrink the region",
                        g.x_max_m - g.x_min_m,
                        g.y_max_m - g.y_min_m,
                        px * 4.0 / 1e9
                    ),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]
    use super::*;

    /// The defaults pass; each key set just outside its range (or to NaN) is refused,
    /// naming that key; a region at 0.1 mm over 3 m x 6 m is refused by its pixel count.
    #[test]
    fn every_range_is_checked_and_named() {
        assert_eq!(PipelineConfig::default().validate(), Ok(()));
        type Edit = fn(&mut PipelineConfig);
        let cases: [(&str, Edit); 13] = [
            ("probability.gamma", |c| c.probability.gamma = f64::NAN),
            ("probability.principal_axis", |c| c.probability.principal_axis = 3),
            ("ground.x_max_m", |c| c.ground.x_max_m = c.ground.x_min_m),
            ("hypotheses.probability_threshold", |c| c.hypotheses.probability_threshold = 7.0),
            ("hypotheses.probability_threshold", |c| c.hypotheses.probability_threshold = f64::NAN),
            ("hypotheses.min_height_toes", |c| c.hypotheses.min_height_toes = 0),
            ("flow.grid_cols", |c| c.flow.grid_cols = 0),
            ("flow.min_tracked_points", |c| c.flow.min_tracked_points = 41),
            // Found by the fuzzer: the product of the grid's sides overflowed.
            ("flow.grid_cols", |c| (c.flow.grid_cols, c.flow.grid_rows) = (usize::MAX, usize::MAX)),
            ("tracking.min_track_length", |c| c.tracking.min_track_length = 0),
            ("decision.max_height_m", |c| c.decision.max_height_m = 0.1),
            ("decision.cut_height_m", |c| c.decision.cut_height_m = f64::INFINITY),
            ("ground.m_per_px", |c| c.ground = GroundConfig { x_min_m: -3.0, x_max_m: 3.0, y_min_m: -3.0, y_max_m: 3.0, m_per_px: 1e-4 }),
        ];
        for (key, edit) in cases {
            let mut c = PipelineConfig::default();
            edit(&mut c);
            let e = c.validate().expect_err(key);
            assert_eq!(e.key, key, "{e}");
        }
    }
}
