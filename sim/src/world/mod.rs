//! The rapier3d world of the harvester: soil, spears, the towed enclosure with its
//! trays, and the robots' tools (one per robot of `robot.count`, each over its own trays).
//!
//! - The soil is a heightfield collider built from the scene's grid; standing spears are
//!   capsule colliders on the same fixed body (fixed until cut: 5–9x cheaper than jointed
//!   spears, shared/NOTES.md). A severed spear keeps a stump (its collider shortened to
//!   the cut height) and its upper part becomes a body of its own: kinematic while the
//!   glove carries it, dynamic after the release or when knocked off by a collateral cut.
//! - The enclosure is a kinematic body following `world_from_rig(t)` with vibration; it
//!   holds the two trays (floor and walls) and the side walls. Water is a damping volume:
//!   a spear whose lowest point is below the water surface inside a tray gets a large
//!   linear damping.
//! - The robot is a kinematic platform (see `robot.rs` for why) carrying the blade and
//!   the glove as sensor colliders that report intersections with standing spears and
//!   with the soil; a blade contact at a relative speed at or above the threshold severs
//!   the spear at the blade's height, a slower one bends it (it stays standing).
//! - `length_unit` is 0.1 m (the scene's scale), which cuts the near-miss contact pairs
//!   among centimetre-thin spears fourfold compared with the default.
//!
//! This module holds the world's types, its stepping and what an observer sees;
//! `build` inserts the bodies, `cutting` handles the tool's contacts and the cut,
//! `parts` follows the severed parts to their landing.

mod build;
mod cutting;
mod parts;

use glam::{Affine3A, DVec3, Vec3};
use rapier3d::prelude::*;

use crate::event::Event;
use crate::robot::Robot;
use crate::trajectory::MotionState;

const KIND_SPEAR: u128 = 1;
const KIND_PART: u128 = 2;
const KIND_GROUND: u128 = 3;
const KIND_RIG: u128 = 4;
const KIND_BLADE: u128 = 5;
const KIND_GLOVE: u128 = 6;

const G_STANDING: Group = Group::GROUP_1;
const G_PART: Group = Group::GROUP_2;
const G_GROUND: Group = Group::GROUP_3;
const G_RIG: Group = Group::GROUP_4;
const G_TOOL: Group = Group::GROUP_5;

fn tag(kind: u128, index: usize) -> u128 {
    (kind << 64) | index as u128
}

fn untag(data: u128) -> (u128, usize) {
    (data >> 64, (data & u128::from(u64::MAX)) as usize)
}

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

/// Physics settings (scenario section `[physics]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsParams {
    /// Physics rate, Hz. Default 1000: the blade moves 2.5 mm a step at cutting speed,
    /// well inside its 6 cm depth, and the ballistic error is below a millimetre.
    /// Range [100, 20000].
    pub rate_hz: f64,
    /// Solver iterations. Default 4 (rapier's default; only falling spears need it).
    /// Range 1..=64.
    pub solver_iterations: usize,
    /// Length unit of the scene, m (contact margins scale with it). Default 0.1. Range
    /// [0.01, 10].
    pub length_unit_m: f64,
}

impl Default for PhysicsParams {
    fn default() -> Self {
        Self { rate_hz: 1000.0, solver_iterations: 4, length_unit_m: 0.1 }
    }
}

impl PhysicsParams {
    /// Checks the values a scenario file can get wrong: `rate_hz` in [100, 20000] Hz
    /// (below, the blade steps past a spear; above, a 5 m bed takes hours),
    /// `solver_iterations` in 1..=64, `length_unit_m` in [0.01, 10] m (rapier's contact
    /// margins scale with it; parry3d panics on a non-positive one).
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the key.
    pub fn validate(&self) -> Result<(), crate::SimError> {
        let bad = |name, value, reason| Err(crate::SimError::InvalidParameter { name, value, reason });
        if !(100.0..=20_000.0).contains(&self.rate_hz) {
            return bad("physics.rate_hz", self.rate_hz, "must be in [100, 20000] Hz");
        }
        if !(1..=64).contains(&self.solver_iterations) {
            return bad("physics.solver_iterations", self.solver_iterations as f64, "must be in 1..=64");
        }
        if !(0.01..=10.0).contains(&self.length_unit_m) {
            return bad("physics.length_unit_m", self.length_unit_m, "must be in [0.01, 10] m");
        }
        Ok(())
    }
}

/// State of a spear in the physics.
#[derive(Debug, Clone, PartialEq, Eq, Copy)]
pub enum SpearStatus {
    /// Untouched by the blade.
    Standing,
    /// Bent by a slow blade; still standing.
    Bent,
    /// Severed.
    Severed,
}

/// One spear's physical record.
#[derive(Debug, Clone)]
pub struct SpearSim {
    /// The scene's spear.
    pub spear: scenes::Spear,
    /// Its standing (then stump) collider.
    pub collider: ColliderHandle,
    /// Status.
    pub status: SpearStatus,
    /// Cut height above the base and blade speed, if severed.
    pub cut: Option<(f64, f64)>,
    /// The severed upper part.
    pub part: Option<(RigidBodyHandle, ColliderHandle)>,
    /// Pose of the part relative to the carrying robot's platform while carried.
    pub carry: Option<Pose>,
    /// The robot whose blade severed it (index into the run's robots), if severed by
    /// a tool.
    pub cut_by: Option<usize>,
    /// Release time, if released.
    pub released_s: Option<f64>,
    /// Landing: (time, in tray, speed, rig-frame COM).
    pub landing: Option<(f64, bool, f64, DVec3)>,
    /// Largest relative speed of a hard impact after the cut, m/s.
    pub max_impact_m_per_s: f64,
    /// Whether the part touched something hard at the previous step.
    pub in_contact: bool,
    /// Touched by the tool while not the swing's target.
    pub touched: bool,
    /// The blade touched the soil during the swing that cut it.
    pub soil_contact: bool,
    /// Whether the part is in the water.
    pub in_water: bool,
    /// Centreline parameter of the cut and the part body's world origin at the cut
    /// (its shape frame is the world frame translated to that origin), if severed.
    pub piece: Option<(f32, Vec3)>,
}

/// A drawable piece of a spear: the whole spear while it stands, else the stump and
/// the severed part, each as the spear's centreline range and a rigid transform of the
/// spear's own (bed) frame into the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpearPiece {
    /// Index of the spear in the bed.
    pub index: usize,
    /// Drawn centreline range [s0, s1] within [0, 1].
    pub s_range: [f32; 2],
    /// Rigid transform of the spear's bed-frame geometry into the world (identity for
    /// the standing spear and the stump).
    pub world_from_shape: Affine3A,
}

/// What an observer sees of the world at one instant (for rendering and recording).
#[derive(Debug, Clone)]
pub struct WorldView<'a> {
    /// Simulated time, s.
    pub t_s: f64,
    /// The rig's pose, vibration included.
    pub world_from_rig: Affine3A,
    /// Every spear piece.
    pub pieces: Vec<SpearPiece>,
    /// The spears' physical records.
    pub spears: &'a [SpearSim],
    /// The robot platform's commanded position, rig frame, m.
    pub platform_rig_m: DVec3,
    /// The rig's nominal travel (what the wheel encoder measures, without its error).
    pub rig_path: &'a scenes::RigPath,
}

/// One robot's tool in the world: the robot, its platform body, the blade and glove
/// sensors, and what the blade did at the last step.
struct Tool {
    robot: Robot,
    platform: RigidBodyHandle,
    blade: ColliderHandle,
    glove: ColliderHandle,
    prev_blade_world: Vec3,
    blade_on_soil: bool,
}

/// What one robot's tool does during a physics step ([`HarvesterWorld::step_robots`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolStep {
    /// The platform's commanded state at the end of the step, rig frame.
    pub next: MotionState,
    /// The spear the robot's current swing aims at (its contacts are not collateral).
    pub target_index: Option<usize>,
    /// Whether the glove may pick up a cut spear (from the pass until the release).
    pub carrying: bool,
    /// Whether the robot lets go of what it carries at the start of the step.
    pub release_now: bool,
}

/// The harvester's physics world.
pub struct HarvesterWorld {
    /// The rapier world.
    pub physics: PhysicsWorld,
    /// The robots' tools, front to back as configured.
    tools: Vec<Tool>,
    tractor: scenes::TractorParams,
    /// The rig's travel: the whole pass at constant speed, or extended by the speed
    /// control as the run goes ([`HarvesterWorld::rig_path_mut`]).
    rig_path: scenes::RigPath,
    rig: RigidBodyHandle,
    /// Spears, in the bed's order.
    pub spears: Vec<SpearSim>,
    time_s: f64,
    steps: u64,
    dt_s: f64,
    /// Events so far.
    pub events: Vec<Event>,
}

fn pose_of(a: &Affine3A) -> Pose {
    let (_, rotation, translation) = a.to_scale_rotation_translation();
    Pose::from_parts(translation, rotation)
}

fn capsule(a: Vec3, b: Vec3, r: f32) -> SharedShape {
    SharedShape::capsule(a, b, r.max(0.001))
}

impl HarvesterWorld {
    fn platform_pose(world_from_rig: &Affine3A, platform_rig_m: DVec3) -> Pose {
        let p = world_from_rig.transform_point3(platform_rig_m.as_vec3());
        let (_, rotation, _) = world_from_rig.to_scale_rotation_translation();
        Pose::from_parts(p, rotation)
    }

    /// Simulated time, s.
    #[must_use]
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Physics step, s.
    #[must_use]
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The rig's pose at `t_s` including vibration.
    #[must_use]
    pub fn world_from_rig(&self, t_s: f64) -> Affine3A {
        self.tractor.world_from_rig_on(&self.rig_path, t_s)
    }

    /// The rig's nominal travel.
    #[must_use]
    pub fn rig_path(&self) -> &scenes::RigPath {
        &self.rig_path
    }

    /// The rig's travel, for the speed control to add knots to (it must only ever
    /// append beyond the present: the physics has already followed the past).
    pub fn rig_path_mut(&mut self) -> &mut scenes::RigPath {
        &mut self.rig_path
    }

    /// World velocity of a rig-frame point moving with `v_rig` at `t_s` (finite
    /// difference of the rig motion over 1 ms).
    fn world_velocity(&self, t_s: f64, p_rig: DVec3, v_rig: DVec3) -> Vec3 {
        let h = 1e-3;
        let a = self.world_from_rig(t_s - h).transform_point3(p_rig.as_vec3());
        let b = self.world_from_rig(t_s + h).transform_point3(p_rig.as_vec3());
        let rot = self.world_from_rig(t_s).matrix3;
        (b - a) / (2.0 * h as f32) + rot * v_rig.as_vec3()
    }

    /// Advances one physics step with the (only) robot's platform commanded to `next`
    /// (rig frame) at the end of the step. `target_index` is the spear the current
    /// swing aims at (its contacts are not collateral) and `carrying` whether the glove
    /// may pick up a cut spear (from the pass until the release).
    pub fn step(&mut self, next: &MotionState, target_index: Option<usize>, carrying: bool, release_now: bool) {
        self.step_robots(&[ToolStep { next: *next, target_index, carrying, release_now }]);
    }

    /// Advances one physics step, robot k's tool doing `tools[k]` (one entry per robot
    /// of the world; missing entries keep their platforms where they are).
    pub fn step_robots(&mut self, tools: &[ToolStep]) {
        // Time from the step count: no drift from summing the step.
        let t_next = (self.steps + 1) as f64 * self.dt_s;
        let world_from_rig = self.world_from_rig(t_next);
        let poses: Vec<Pose> = tools.iter().map(|c| Self::platform_pose(&world_from_rig, c.next.position_m)).collect();
        for (tool, pose) in self.tools.iter().zip(&poses) {
            if let Some(b) = self.physics.bodies.get_mut(tool.platform) {
                b.set_next_kinematic_position(*pose);
            }
        }
        if let Some(b) = self.physics.bodies.get_mut(self.rig) {
            b.set_next_kinematic_position(pose_of(&world_from_rig));
        }
        // Release first (at the start of the step), then move what is still carried.
        for (k, c) in tools.iter().enumerate() {
            if c.release_now {
                self.release_all(k, &c.next);
            }
        }
        for s in &self.spears {
            if let (Some(offset), Some((body, _)), Some(pose)) = (s.carry, s.part, s.cut_by.and_then(|k| poses.get(k)))
                && let Some(b) = self.physics.bodies.get_mut(body)
            {
                b.set_next_kinematic_position(*pose * offset);
            }
        }
        self.physics.step();
        self.steps += 1;
        self.time_s = t_next;
        for (k, c) in tools.iter().enumerate().take(self.tools.len()) {
            self.tool_contacts(k, c.target_index, c.carrying);
        }
        self.track_parts();
    }

    /// How many robots the world holds.
    #[must_use]
    pub fn robot_count(&self) -> usize {
        self.tools.len()
    }

    /// Whether spear `i`'s severed part rests in one of `trays`: its centre of mass over
    /// the tray's floor (between its walls) and its lowest point below the rim. A part
    /// longer than the tray is wide may lean against the outer wall with its centre of
    /// mass above the rim; it is still in the tray.
    #[must_use]
    pub fn part_in_tray(&self, i: usize, trays: &[crate::robot_params::TrayParams]) -> bool {
        let Some((body, collider)) = self.spears.get(i).and_then(|s| s.part) else { return false };
        let (Some(b), Some(c)) = (self.physics.bodies.get(body), self.physics.colliders.get(collider)) else { return false };
        let rig_from_world = self.world_from_rig(self.time_s).inverse();
        let com = rig_from_world.transform_point3(b.translation()).as_dvec3();
        let lowest = rig_from_world.transform_point3(Vec3::new(b.translation().x, b.translation().y, c.compute_aabb().mins.z)).as_dvec3().z;
        trays.iter().any(|t| t.contains([com.x, com.y, t.water_z_m]) && lowest <= t.rim_z_m && com.z >= t.floor_z_m - 0.01)
    }

    /// Rig-frame centre of mass of a severed spear's part.
    #[must_use]
    pub fn part_position_rig(&self, i: usize) -> Option<DVec3> {
        let (body, _) = self.spears.get(i)?.part?;
        let b = self.physics.bodies.get(body)?;
        Some(self.world_from_rig(self.time_s).inverse().transform_point3(b.translation()).as_dvec3())
    }

    /// Position of the platform's rapier body after the last step, rig frame, m: the
    /// body's world translation taken into the rig frame of the current time (in `f64`,
    /// from the `f32` poses). `None` only if the body is missing.
    #[must_use]
    pub fn platform_body_rig_m(&self) -> Option<DVec3> {
        self.platform_body_rig_m_of(0)
    }

    /// [`HarvesterWorld::platform_body_rig_m`] of robot `k`.
    #[must_use]
    pub fn platform_body_rig_m_of(&self, k: usize) -> Option<DVec3> {
        let b = self.physics.bodies.get(self.tools.get(k)?.platform)?;
        let rig = self.world_from_rig(self.time_s).as_daffine3();
        Some(rig.inverse().transform_point3(b.translation().as_dvec3()))
    }

    /// The world as an observer sees it now; `platform_rig_m` is the platform's
    /// commanded position (rig frame, m).
    #[must_use]
    pub fn view(&self, platform_rig_m: DVec3) -> WorldView<'_> {
        let mut pieces = Vec::with_capacity(self.spears.len() + 8);
        for (index, s) in self.spears.iter().enumerate() {
            let body = s.part.and_then(|(b, _)| self.physics.bodies.get(b));
            match (s.piece, body) {
                (Some((s_cut, origin)), Some(b)) => {
                    pieces.push(SpearPiece { index, s_range: [0.0, s_cut], world_from_shape: Affine3A::IDENTITY });
                    let p = b.position();
                    let world_from_body = Affine3A::from_rotation_translation(p.rotation, p.translation);
                    let world_from_shape = world_from_body * Affine3A::from_translation(-origin);
                    pieces.push(SpearPiece { index, s_range: [s_cut, 1.0], world_from_shape });
                }
                _ => pieces.push(SpearPiece { index, s_range: [0.0, 1.0], world_from_shape: Affine3A::IDENTITY }),
            }
        }
        WorldView {
            t_s: self.time_s,
            world_from_rig: self.world_from_rig(self.time_s),
            pieces,
            spears: &self.spears,
            platform_rig_m,
            rig_path: &self.rig_path,
        }
    }

    /// Whether any part is still carried.
    #[must_use]
    pub fn carrying(&self) -> bool {
        self.spears.iter().any(|s| s.carry.is_some())
    }
}
