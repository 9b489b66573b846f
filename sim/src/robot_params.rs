//! Parameters of the harvesting robot: delta geometry, mount, limits, masses, tool,
//! swing, trays and cutting (the `[robot]` section of a scenario file).

use serde::{Deserialize, Serialize};

use crate::delta_geometry::DeltaGeometry;
use crate::error::SimError;
use crate::motion_limits::MotionLimits;

/// Masses of the moving parts, for the inverse-dynamics torque check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmMasses {
    /// Platform with glove and blade, kg. Default 1.0.
    pub platform_kg: f64,
    /// One upper arm (carbon tube with its elbow), kg. Default 1.2.
    pub upper_arm_kg: f64,
    /// One forearm parallelogram (two rods), kg; half is lumped at the elbow, half at
    /// the platform (the usual simplification of delta dynamics). Default 0.4.
    pub forearm_kg: f64,
}

impl Default for ArmMasses {
    fn default() -> Self {
        Self { platform_kg: 1.0, upper_arm_kg: 1.2, forearm_kg: 0.4 }
    }
}

/// The end effector: a glove with a fixed blade at its bottom, no moving parts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToolParams {
    /// Distance from the platform centre down to the blade's plane, m. Default 0.15.
    pub length_m: f64,
    /// Blade half extents (x along travel, y along the swing, z thickness), m.
    /// Default (0.011, 0.015, 0.003): a 2.2 cm wide blade, as wide as the thickest
    /// spear (22 mm, market grade "large") and narrow enough to pass between
    /// cluster neighbours.
    pub blade_half_extents_m: [f64; 3],
    /// Glove half extents (a palm standing on the blade), m. Default (0.010, 0.012, 0.06).
    pub glove_half_extents_m: [f64; 3],
}

impl Default for ToolParams {
    fn default() -> Self {
        Self { length_m: 0.15, blade_half_extents_m: [0.011, 0.015, 0.003], glove_half_extents_m: [0.010, 0.012, 0.06] }
    }
}

/// Shape of the cut-and-throw swing (thesis §3.3.1, figure 3.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwingParams {
    /// Blade height above the ground at the cut, m. Default 0.02 (docs/design.md §5.2).
    pub cut_height_m: f64,
    /// Blade speed through the spear, relative to the ground, m/s. Default 2.5.
    pub cutting_speed_m_per_s: f64,
    /// Straight blade travel at cutting speed before the spear, m. Default 0.015.
    pub approach_lead_m: f64,
    /// Straight blade travel at cutting speed after the spear, m. Default 0.01 (the
    /// blade reaches 15 mm beyond its centre already).
    pub follow_through_m: f64,
    /// Blade rise from the cut to the release, m. Default 0.14.
    pub lift_m: f64,
    /// Horizontal travel from the end of the follow-through to the release, m.
    /// Default 0.10.
    pub release_travel_m: f64,
    /// Blade height of the waiting pose, m. Default 0.30 (above the tallest spears).
    pub hover_height_m: f64,
    /// |y| of the waiting pose on either side, m. Default 0.30.
    pub hover_y_m: f64,
    /// How far ahead of the robot's axis (towards the cameras, +x) the waiting pose
    /// is, m. Default 0.2: targets come from the front and move back with the rig's
    /// speed, so a swing that starts ahead of them does not overshoot the front of the
    /// workspace to match their motion.
    pub hover_ahead_m: f64,
    /// Largest swing angle of the blade pass away from the y axis, rad. The planner
    /// tries angles up to this one to keep the blade clear of known neighbours.
    /// Default π/2 (90°: with both sides, every direction is available; the throw
    /// turns the carried spear towards its tray).
    pub max_pass_angle_rad: f64,
    /// Most known neighbours a swing may touch; a target that cannot be cut with
    /// fewer is left standing (a miss). Default 0: with the thesis's bar at 5 %
    /// collateral damage, one touched neighbour in a cluster costs about as much as
    /// one missed spear, and a touched spear may be a future harvest.
    pub max_predicted_contacts: usize,
    /// Height above the cut from which the approach drops onto the pass, m.
    /// Default 0.08 (above the short spears around a target).
    pub dive_height_m: f64,
    /// Duration of the drop, s. Default 0.08 (what the acceleration limit allows
    /// for a near-vertical drop that turns into the pass at cutting speed).
    pub dive_s: f64,
    /// Horizontal motion at the top of the drop, as a fraction of the ground's motion
    /// in the rig frame: 1 drops vertically onto the spear, 0 starts the drop at rest
    /// in the rig. Default 0.5 (measured over eight 5 m beds: as clean as 1 at
    /// 1 m/s, and more reachable swings at 2 m/s, where matching the ground's motion
    /// makes approaches overshoot the front of the workspace).
    pub dive_ground_fraction: f64,
}

impl Default for SwingParams {
    fn default() -> Self {
        Self {
            cut_height_m: 0.02,
            cutting_speed_m_per_s: 2.5,
            approach_lead_m: 0.015,
            follow_through_m: 0.01,
            lift_m: 0.14,
            release_travel_m: 0.10,
            hover_height_m: 0.30,
            hover_y_m: 0.30,
            hover_ahead_m: 0.2,
            max_pass_angle_rad: std::f64::consts::FRAC_PI_2,
            max_predicted_contacts: 0,
            dive_height_m: 0.08,
            dive_s: 0.08,
            dive_ground_fraction: 0.5,
        }
    }
}

/// The two water-filled collection trays, mirrored about y = 0 (rig frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrayParams {
    /// |y| of the inner wall, m. Default 0.52 (just outside a 1 m bed).
    pub inner_y_m: f64,
    /// |y| of the outer wall, m. Default 0.69 (inside the 0.7 m enclosure).
    pub outer_y_m: f64,
    /// Rear and front wall x, rig frame, m. Default (-1.05, -0.15).
    pub x_range_m: [f64; 2],
    /// Floor height, m. Default 0.05.
    pub floor_z_m: f64,
    /// Rim height, m. Default 0.15.
    pub rim_z_m: f64,
    /// Water surface height, m. Default 0.12.
    pub water_z_m: f64,
    /// Damping of a spear in the water, 1/s: its velocity relative to the tray (linear)
    /// and its rotation decay at this rate. Default 12.
    pub water_damping_per_s: f64,
}

impl Default for TrayParams {
    fn default() -> Self {
        Self {
            inner_y_m: 0.52,
            outer_y_m: 0.69,
            x_range_m: [-1.05, -0.15],
            floor_z_m: 0.05,
            rim_z_m: 0.15,
            water_z_m: 0.12,
            water_damping_per_s: 12.0,
        }
    }
}

impl TrayParams {
    /// Centre of the water surface of the tray on side `side` (+1 left, -1 right), rig frame.
    #[must_use]
    pub fn landing_point_m(&self, side: f64) -> [f64; 3] {
        [0.5 * (self.x_range_m[0] + self.x_range_m[1]), side * 0.5 * (self.inner_y_m + self.outer_y_m), self.water_z_m]
    }

    /// Whether a rig-frame point lies inside a tray (below the rim).
    #[must_use]
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let y = p[1].abs();
        (self.x_range_m[0]..=self.x_range_m[1]).contains(&p[0])
            && (self.inner_y_m..=self.outer_y_m).contains(&y)
            && (self.floor_z_m - 0.01..=self.rim_z_m).contains(&p[2])
    }
}

/// When a blade contact severs a spear.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CutParams {
    /// Smallest blade speed relative to the spear that severs it, m/s; a slower blade
    /// bends or damages the spear, which stays standing. Default 1.0.
    pub speed_threshold_m_per_s: f64,
    /// Impact speed on anything but water above which a harvested spear counts as
    /// damaged, m/s. Default 2.5.
    pub bruise_speed_m_per_s: f64,
    /// Water-entry speed above which a harvested spear counts as damaged, m/s. Default 6.
    pub water_entry_damage_speed_m_per_s: f64,
}

impl Default for CutParams {
    fn default() -> Self {
        Self { speed_threshold_m_per_s: 1.0, bruise_speed_m_per_s: 2.5, water_entry_damage_speed_m_per_s: 6.0 }
    }
}

/// Everything about the robot (scenario section `[robot]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Delta geometry.
    pub geometry: DeltaGeometry,
    /// Robot base frame origin (centre of the motor plane) in the rig frame, m.
    /// Default (-0.6, 0, 1.15): behind the camera bar, so that targets are tracked
    /// before they reach the workspace (x from -1.165 to -0.035), and high enough
    /// that the cut depth (0.98 m below the motors) is in the full-diameter zone.
    pub mount_m: [f64; 3],
    /// Motion limits.
    pub limits: MotionLimits,
    /// Masses of the moving parts.
    pub masses: ArmMasses,
    /// The glove and blade.
    pub tool: ToolParams,
    /// The cut-and-throw swing.
    pub swing: SwingParams,
    /// The collection trays.
    pub trays: TrayParams,
    /// Cutting and damage thresholds.
    pub cut: CutParams,
    /// How the next cut is chosen: `"edf"` (earliest deadline first) or `"lookahead"`.
    pub scheduler: crate::scheduler::SchedulerKind,
    /// How many robots the rig carries, 1 to 4. Default 1.
    pub count: usize,
    /// Each robot's base frame origin in the rig frame, m, one `[x, y, z]` per robot;
    /// empty (the default): robot k at `mount_m` moved back along the direction of
    /// travel by k times [`RobotParams::default_spacing_m`] (1.25 m: the arms cannot
    /// meet, each robot over its own pair of trays). With one entry, that entry is the
    /// robot's mount.
    pub mounts_m: Mounts,
}

/// Up to four robot mounts in the rig frame, m (`robot.mounts_m`): written as a list of
/// `[x, y, z]`, held in a fixed array so that [`RobotParams`] stays `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(try_from = "Vec<[f64; 3]>", into = "Vec<[f64; 3]>")]
pub struct Mounts {
    len: usize,
    mounts_m: [[f64; 3]; MAX_ROBOTS],
}

/// The most robots a rig carries.
pub const MAX_ROBOTS: usize = 4;

impl TryFrom<Vec<[f64; 3]>> for Mounts {
    type Error = String;
    fn try_from(v: Vec<[f64; 3]>) -> Result<Self, String> {
        if v.len() > MAX_ROBOTS {
            return Err(format!("robot.mounts_m: {} mounts given, at most {MAX_ROBOTS}", v.len()));
        }
        let mut mounts_m = [[0.0; 3]; MAX_ROBOTS];
        mounts_m[..v.len()].copy_from_slice(&v);
        Ok(Self { len: v.len(), mounts_m })
    }
}

impl From<Mounts> for Vec<[f64; 3]> {
    fn from(m: Mounts) -> Self {
        m.as_slice().to_vec()
    }
}

impl Mounts {
    /// The mounts given, m.
    #[must_use]
    pub fn as_slice(&self) -> &[[f64; 3]] {
        &self.mounts_m[..self.len]
    }
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            geometry: DeltaGeometry::default(),
            mount_m: [-0.6, 0.0, 1.15],
            limits: MotionLimits::default(),
            masses: ArmMasses::default(),
            tool: ToolParams::default(),
            swing: SwingParams::default(),
            trays: TrayParams::default(),
            cut: CutParams::default(),
            scheduler: crate::scheduler::SchedulerKind::default(),
            count: 1,
            mounts_m: Mounts::default(),
        }
    }
}

impl RobotParams {
    /// Checks the values a scenario file can get wrong.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the first offending key.
    pub fn validate(&self) -> Result<(), SimError> {
        self.geometry.validate()?;
        let l = &self.limits;
        let s = &self.swing;
        let positive = [
            ("robot.limits.max_speed_m_per_s", l.max_speed_m_per_s),
            ("robot.limits.max_acceleration_m_per_s2", l.max_acceleration_m_per_s2),
            ("robot.limits.max_jerk_m_per_s3", l.max_jerk_m_per_s3),
            ("robot.limits.max_joint_speed_rad_per_s", l.max_joint_speed_rad_per_s),
            ("robot.limits.max_joint_torque_n_m", l.max_joint_torque_n_m),
            ("robot.limits.working_radius_m", l.working_radius_m),
            ("robot.masses.platform_kg", self.masses.platform_kg),
            ("robot.tool.length_m", self.tool.length_m),
            ("robot.swing.cut_height_m", s.cut_height_m),
            ("robot.swing.cutting_speed_m_per_s", s.cutting_speed_m_per_s),
            ("robot.swing.approach_lead_m", s.approach_lead_m),
            ("robot.swing.follow_through_m", s.follow_through_m),
            ("robot.swing.lift_m", s.lift_m),
            ("robot.swing.hover_height_m", s.hover_height_m),
            ("robot.swing.dive_height_m", s.dive_height_m),
            ("robot.swing.dive_s", s.dive_s),
            ("robot.cut.speed_threshold_m_per_s", self.cut.speed_threshold_m_per_s),
            ("robot.trays.water_damping_per_s", self.trays.water_damping_per_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(SimError::InvalidParameter { name, value, reason: "must be finite and > 0" });
            }
        }
        if !(0.0..=1.0).contains(&s.dive_ground_fraction) {
            return Err(SimError::InvalidParameter {
                name: "robot.swing.dive_ground_fraction",
                value: s.dive_ground_fraction,
                reason: "must be in [0, 1]",
            });
        }
        if s.cutting_speed_m_per_s > l.max_speed_m_per_s {
            return Err(SimError::InvalidParameter {
                name: "robot.swing.cutting_speed_m_per_s",
                value: s.cutting_speed_m_per_s,
                reason: "must not exceed robot.limits.max_speed_m_per_s",
            });
        }
        if l.joint_min_rad >= l.joint_max_rad || l.joint_min_rad.is_nan() || l.joint_max_rad.is_nan() {
            return Err(SimError::InvalidParameter {
                name: "robot.limits.joint_min_rad",
                value: l.joint_min_rad,
                reason: "must be below robot.limits.joint_max_rad",
            });
        }
        let t = &self.trays;
        if !(t.inner_y_m < t.outer_y_m && t.x_range_m[0] < t.x_range_m[1] && t.floor_z_m < t.water_z_m && t.water_z_m < t.rim_z_m) {
            return Err(SimError::InvalidParameter {
                name: "robot.trays",
                value: t.inner_y_m,
                reason: "needs inner_y_m < outer_y_m, x_range_m ascending, floor < water < rim",
            });
        }
        if self.mount_m.iter().any(|v| !v.is_finite()) {
            return Err(SimError::InvalidParameter { name: "robot.mount_m", value: f64::NAN, reason: "must be finite" });
        }
        if !(1..=MAX_ROBOTS).contains(&self.count) {
            return Err(SimError::InvalidParameter { name: "robot.count", value: self.count as f64, reason: "must be 1 to 4" });
        }
        let given = self.mounts_m.as_slice();
        if !given.is_empty() && given.len() != self.count {
            return Err(SimError::InvalidParameter {
                name: "robot.mounts_m",
                value: given.len() as f64,
                reason: "must give one [x, y, z] per robot (robot.count), or none",
            });
        }
        if given.iter().flatten().any(|v| !v.is_finite()) {
            return Err(SimError::InvalidParameter { name: "robot.mounts_m", value: f64::NAN, reason: "must be finite" });
        }
        self.check_robots_apart()
    }

    /// Robot `k`'s mount in the rig frame, m (see [`RobotParams::mounts_m`]).
    #[must_use]
    pub fn mount_of(&self, k: usize) -> [f64; 3] {
        match self.mounts_m.as_slice().get(k) {
            Some(m) => *m,
            None => {
                let back = k as f64 * self.default_spacing_m();
                [self.mount_m[0] - back, self.mount_m[1], self.mount_m[2]]
            }
        }
    }

    /// How far apart the default mounts are along the rig, m: the arms' full
    /// horizontal span (twice the base triangle's inner radius plus the upper arm) and
    /// 0.1 m, so that no two robots' arms can meet whatever they do, and at least a
    /// tray length (each robot over its own trays). 1.25 m for the default geometry.
    #[must_use]
    pub fn default_spacing_m(&self) -> f64 {
        let g = &self.geometry;
        let span = 2.0 * (0.5 * g.base_side_m / 3.0_f64.sqrt() + g.upper_arm_m) + 0.1;
        span.max(self.trays.x_range_m[1] - self.trays.x_range_m[0])
    }

    /// The parameters of robot `k` alone: its mount, and its trays moved along x with
    /// it from where `mount_m`'s robot has them.
    #[must_use]
    pub fn robot(&self, k: usize) -> Self {
        let m = self.mount_of(k);
        let dx = m[0] - self.mount_m[0];
        let mut trays = self.trays;
        trays.x_range_m = [trays.x_range_m[0] + dx, trays.x_range_m[1] + dx];
        Self { mount_m: m, trays, count: 1, mounts_m: Mounts::default(), ..*self }
    }

    /// Each robot's parameters ([`RobotParams::robot`]), front to back as given.
    #[must_use]
    pub fn robots(&self) -> Vec<Self> {
        (0..self.count.clamp(1, MAX_ROBOTS)).map(|k| self.robot(k)).collect()
    }

    /// Robots whose trays overlap along the rig are refused (each robot throws into
    /// its own pair). Their workspaces may overlap: the runner checks every swing
    /// against the other robots' committed motion before it starts (`sim::runner`),
    /// and their waiting poses when the run starts.
    fn check_robots_apart(&self) -> Result<(), SimError> {
        let robots = self.robots();
        for (a, ra) in robots.iter().enumerate() {
            for rb in &robots[a + 1..] {
                let (ta, tb) = (ra.trays.x_range_m, rb.trays.x_range_m);
                if ta[0] < tb[1] - 1e-9 && tb[0] < ta[1] - 1e-9 {
                    return Err(SimError::InvalidParameter {
                        name: "robot.mounts_m",
                        value: (ra.mount_m[0] - rb.mount_m[0]).abs(),
                        reason: "two robots' trays overlap along the rig: mount them at least a tray length apart",
                    });
                }
            }
        }
        Ok(())
    }

    /// The tool's largest half extent from the platform's axis, m (blade or glove).
    #[must_use]
    pub fn tool_extent_m(&self) -> f64 {
        let t = &self.tool;
        let b = t.blade_half_extents_m[0].hypot(t.blade_half_extents_m[1]);
        let g = t.glove_half_extents_m[0].hypot(t.glove_half_extents_m[1]);
        b.max(g)
    }
}
