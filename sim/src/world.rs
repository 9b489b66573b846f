//! The rapier3d world of the harvester: soil, spears, the towed enclosure with its
//! trays, and the robot's tool.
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

use glam::{Affine3A, DVec3, Quat, Vec3};
use rapier3d::prelude::*;

use crate::event::{Event, ToolPart};
use crate::robot::Robot;
use crate::swing::SPEAR_DENSITY_KG_PER_M3;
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
    pub rate_hz: f64,
    /// Solver iterations. Default 4 (rapier's default; only falling spears need it).
    pub solver_iterations: usize,
    /// Length unit of the scene, m (contact margins scale with it). Default 0.1.
    pub length_unit_m: f64,
}

impl Default for PhysicsParams {
    fn default() -> Self {
        Self { rate_hz: 1000.0, solver_iterations: 4, length_unit_m: 0.1 }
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
    /// Pose of the part relative to the platform while carried.
    pub carry: Option<Pose>,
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
}

/// The harvester's physics world.
pub struct HarvesterWorld {
    /// The rapier world.
    pub physics: PhysicsWorld,
    robot: Robot,
    tractor: scenes::TractorParams,
    platform: RigidBodyHandle,
    blade: ColliderHandle,
    glove: ColliderHandle,
    rig: RigidBodyHandle,
    /// Spears, in the bed's order.
    pub spears: Vec<SpearSim>,
    time_s: f64,
    steps: u64,
    dt_s: f64,
    prev_blade_world: Vec3,
    blade_on_soil: bool,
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
    /// Builds the world for a bed. The robot starts at rest at `start` (platform,
    /// rig frame).
    #[must_use]
    pub fn new(
        bed: &scenes::Bed,
        tractor: &scenes::TractorParams,
        robot: &Robot,
        physics_params: &PhysicsParams,
        start: &MotionState,
    ) -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vec3::new(0.0, 0.0, -crate::robot::GRAVITY_M_PER_S2 as f32);
        let rate = if physics_params.rate_hz.is_finite() && physics_params.rate_hz >= 100.0 { physics_params.rate_hz } else { 1000.0 };
        physics.integration_parameters.dt = (1.0 / rate) as f32;
        physics.integration_parameters.length_unit = physics_params.length_unit_m as f32;
        physics.integration_parameters.num_solver_iterations = physics_params.solver_iterations.max(1);

        // Soil and standing spears on one fixed body.
        let bed_body = physics.insert_body(RigidBodyBuilder::fixed());
        let hf = &bed.soil;
        if hf.nx >= 2 && hf.ny >= 2 {
            let (lo, hi) = hf.extent_m();
            let size = hi - lo;
            // parry's heightfield lies in its local x-z plane with heights along y; a
            // +90° turn about x maps local y to world z and local z to world -y, so row r
            // (local z growing) holds grid row ny-1-r.
            let heights = Array2::from_fn(hf.ny, hf.nx, |r, c| hf.node(c, hf.ny - 1 - r));
            let centre = (lo + hi) * 0.5;
            let shape = SharedShape::heightfield(heights, Vec3::new(size.x, 1.0, size.y));
            let pose = Pose::from_parts(Vec3::new(centre.x, centre.y, 0.0), Quat::from_rotation_x(std::f32::consts::FRAC_PI_2));
            physics.insert_collider(
                ColliderBuilder::new(shape)
                    .position(pose)
                    .collision_groups(groups(G_GROUND, G_PART | G_TOOL))
                    .user_data(tag(KIND_GROUND, 0)),
                Some(bed_body),
            );
        }
        let mut spears = Vec::with_capacity(bed.spears.len());
        for (i, s) in bed.spears.iter().enumerate() {
            let c = physics.insert_collider(
                ColliderBuilder::new(capsule(s.point_at(0.0), s.point_at(1.0), s.radius_at(0.3)))
                    .collision_groups(groups(G_STANDING, G_PART | G_TOOL))
                    .user_data(tag(KIND_SPEAR, i)),
                Some(bed_body),
            );
            spears.push(SpearSim {
                spear: s.clone(),
                collider: c,
                status: SpearStatus::Standing,
                cut: None,
                part: None,
                carry: None,
                released_s: None,
                landing: None,
                max_impact_m_per_s: 0.0,
                in_contact: false,
                touched: false,
                soil_contact: false,
                in_water: false,
                piece: None,
            });
        }

        // The enclosure with trays and side walls (rig frame geometry).
        let world_from_rig = tractor.world_from_rig(0.0);
        let rig = physics.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose_of(&world_from_rig)));
        let t = &robot.params.trays;
        let (x0, x1) = (t.x_range_m[0] as f32, t.x_range_m[1] as f32);
        let wall = 0.005_f32;
        let cx = 0.5 * (x0 + x1);
        let hx = 0.5 * (x1 - x0);
        for side in [-1.0_f32, 1.0] {
            let (yi, yo) = (t.inner_y_m as f32, t.outer_y_m as f32);
            let cy = side * 0.5 * (yi + yo);
            let hy = 0.5 * (yo - yi);
            let (zf, zr) = (t.floor_z_m as f32, t.rim_z_m as f32);
            let hz = 0.5 * (zr - zf);
            let boxes = [
                (Vec3::new(cx, cy, zf - wall), Vec3::new(hx, hy, wall)),
                (Vec3::new(cx, side * yi, zf + hz), Vec3::new(hx, wall, hz)),
                (Vec3::new(cx, side * yo, zf + hz), Vec3::new(hx, wall, hz)),
                (Vec3::new(x0, cy, zf + hz), Vec3::new(wall, hy, hz)),
                (Vec3::new(x1, cy, zf + hz), Vec3::new(wall, hy, hz)),
                // Enclosure side wall above the tray.
                (Vec3::new(0.0, side * 0.71, 0.6), Vec3::new(1.2, wall, 0.6)),
            ];
            for (c, h) in boxes {
                physics.insert_collider(
                    ColliderBuilder::cuboid(h.x, h.y, h.z)
                        .translation(c)
                        .collision_groups(groups(G_RIG, G_PART))
                        .user_data(tag(KIND_RIG, 0)),
                    Some(rig),
                );
            }
        }

        // The robot's platform with the blade and glove sensors.
        let platform_world = Self::platform_pose(&world_from_rig, start.position_m);
        let platform = physics.insert_body(RigidBodyBuilder::kinematic_position_based().pose(platform_world));
        let tool = &robot.params.tool;
        let b = tool.blade_half_extents_m.map(|v| v as f32);
        let g = tool.glove_half_extents_m.map(|v| v as f32);
        let len = tool.length_m as f32;
        let sensor = |hx: f32, hy: f32, hz: f32, z: f32, kind: u128| {
            ColliderBuilder::cuboid(hx, hy, hz)
                .translation(Vec3::new(0.0, 0.0, z))
                .sensor(true)
                .active_collision_types(ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED)
                .collision_groups(groups(G_TOOL, G_STANDING | G_GROUND))
                .user_data(tag(kind, 0))
        };
        let blade = physics.insert_collider(sensor(b[0], b[1], b[2], -len, KIND_BLADE), Some(platform));
        let glove = physics.insert_collider(sensor(g[0], g[1], g[2], -len + b[2] + g[2], KIND_GLOVE), Some(platform));
        let prev_blade_world = platform_world.transform_point(Vec3::new(0.0, 0.0, -len));
        Self {
            physics,
            robot: *robot,
            tractor: *tractor,
            platform,
            blade,
            glove,
            rig,
            spears,
            time_s: 0.0,
            steps: 0,
            dt_s: 1.0 / rate,
            prev_blade_world,
            blade_on_soil: false,
            events: Vec::new(),
        }
    }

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
        self.tractor.world_from_rig(t_s as f32)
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

    /// Advances one physics step with the platform commanded to `next` (rig frame) at
    /// the end of the step. `target_index` is the spear the current swing aims at (its
    /// contacts are not collateral) and `carrying` whether the glove may pick up a cut
    /// spear (from the pass until the release).
    pub fn step(&mut self, next: &MotionState, target_index: Option<usize>, carrying: bool, release_now: bool) {
        // Time from the step count: no drift from summing the step.
        let t_next = (self.steps + 1) as f64 * self.dt_s;
        let world_from_rig = self.world_from_rig(t_next);
        let platform_pose = Self::platform_pose(&world_from_rig, next.position_m);
        if let Some(b) = self.physics.bodies.get_mut(self.platform) {
            b.set_next_kinematic_position(platform_pose);
        }
        if let Some(b) = self.physics.bodies.get_mut(self.rig) {
            b.set_next_kinematic_position(pose_of(&world_from_rig));
        }
        // Release first (at the start of the step), then move what is still carried.
        if release_now {
            self.release_all(next);
        }
        for s in &self.spears {
            if let (Some(offset), Some((body, _))) = (s.carry, s.part)
                && let Some(b) = self.physics.bodies.get_mut(body)
            {
                b.set_next_kinematic_position(platform_pose * offset);
            }
        }
        self.physics.step();
        self.steps += 1;
        self.time_s = t_next;
        self.after_step(target_index, carrying);
    }

    fn release_all(&mut self, state: &MotionState) {
        let t = self.time_s;
        let v_world = self.world_velocity(t, state.position_m, state.velocity_m_per_s);
        let rig_from_world = self.world_from_rig(t).inverse();
        for i in 0..self.spears.len() {
            let Some((body, _)) = self.spears[i].part else { continue };
            if self.spears[i].carry.take().is_none() {
                continue;
            }
            let mut com = Vec3::ZERO;
            if let Some(b) = self.physics.bodies.get_mut(body) {
                b.set_body_type(RigidBodyType::Dynamic, true);
                b.set_linvel(v_world, true);
                b.set_angvel(Vec3::ZERO, true);
                com = b.translation();
            }
            self.spears[i].released_s = Some(t);
            // Analytic landing of the centre of mass from the actual release state, in
            // the rig frame (the trays move with it).
            let com_rig = rig_from_world.transform_point3(com).as_dvec3();
            let half = 0.5 * self.spears[i].spear.height_m as f64 - 0.5 * self.spears[i].cut.map_or(0.0, |c| c.0);
            let v_rig = state.velocity_m_per_s;
            let z_land = self.robot.params.trays.water_z_m + half;
            let predicted = crate::ballistics::landing(com_rig, v_rig, z_land).map_or(com_rig, |l| l.1);
            self.events.push(Event::Release { t_s: t, spear_id: self.spears[i].spear.id, predicted_landing_m: predicted.to_array() });
        }
    }

    fn after_step(&mut self, target_index: Option<usize>, carrying: bool) {
        let t = self.time_s;
        let blade_world = self.physics.colliders.get(self.blade).map_or(self.prev_blade_world, |c| c.translation());
        let blade_v = (blade_world - self.prev_blade_world) / self.dt_s as f32;
        self.prev_blade_world = blade_world;
        // Tool contacts.
        let mut touches: Vec<(usize, ToolPart)> = Vec::new();
        let mut soil = false;
        for (tool, part) in [(self.blade, ToolPart::Blade), (self.glove, ToolPart::Glove)] {
            for (c1, c2, hit) in self.physics.narrow_phase.intersection_pairs_with(tool) {
                if !hit {
                    continue;
                }
                let other = if c1 == tool { c2 } else { c1 };
                let Some(co) = self.physics.colliders.get(other) else { continue };
                match untag(co.user_data) {
                    (KIND_SPEAR, i) => touches.push((i, part)),
                    (KIND_GROUND, _) if part == ToolPart::Blade => soil = true,
                    _ => {}
                }
            }
        }
        touches.sort_by_key(|&(i, p)| (i, p == ToolPart::Glove));
        touches.dedup_by_key(|(i, _)| *i);
        if soil && !self.blade_on_soil {
            self.events.push(Event::SoilContact { t_s: t, target_id: target_index.map(|i| self.spears[i].spear.id) });
            if let Some(i) = target_index {
                self.spears[i].soil_contact = true;
            }
        }
        self.blade_on_soil = soil;
        for (i, part) in touches {
            let is_target = Some(i) == target_index;
            let status = self.spears[i].status;
            if status == SpearStatus::Severed {
                continue; // a stump
            }
            if !is_target && !self.spears[i].touched {
                self.spears[i].touched = true;
                self.events.push(Event::Contact { t_s: t, spear_id: self.spears[i].spear.id, tool: part });
            }
            if part == ToolPart::Blade {
                let speed = f64::from(blade_v.length());
                let base_z = f64::from(self.spears[i].spear.base_m.z);
                let height = f64::from(blade_world.z) - base_z;
                if speed >= self.robot.params.cut.speed_threshold_m_per_s {
                    self.sever(i, height, speed, is_target && carrying);
                } else if status == SpearStatus::Standing {
                    self.spears[i].status = SpearStatus::Bent;
                    self.events.push(Event::Damage { t_s: t, spear_id: self.spears[i].spear.id, blade_speed_m_per_s: speed });
                }
            }
        }
        self.track_parts();
    }

    fn sever(&mut self, i: usize, height_m: f64, speed: f64, carry: bool) {
        let t = self.time_s;
        let s = self.spears[i].spear.clone();
        // Centreline parameter at the cut height (bisection; heights grow along s).
        let (mut lo, mut hi) = (0.0_f32, 1.0_f32);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if f64::from(s.height_at(mid)) < height_m { lo = mid } else { hi = mid }
        }
        let sc = 0.5 * (lo + hi);
        let cut_point = s.point_at(sc);
        let r = s.radius_at(0.5 * (sc + 1.0));
        if let Some(c) = self.physics.colliders.get_mut(self.spears[i].collider) {
            c.set_shape(capsule(s.point_at(0.0), cut_point, s.radius_at(0.0)));
        }
        let tip = s.point_at(1.0);
        let mid = 0.5 * (cut_point + tip);
        let builder = if carry { RigidBodyBuilder::kinematic_position_based() } else { RigidBodyBuilder::dynamic() };
        let body = self.physics.insert_body(builder.translation(mid).ccd_enabled(true));
        let collider = self.physics.insert_collider(
            ColliderBuilder::new(capsule(cut_point - mid, tip - mid, r))
                .density(SPEAR_DENSITY_KG_PER_M3 as f32)
                .friction(0.6)
                .restitution(0.1)
                .collision_groups(groups(G_PART, G_STANDING | G_PART | G_GROUND | G_RIG))
                .user_data(tag(KIND_PART, i)),
            Some(body),
        );
        let rec = &mut self.spears[i];
        rec.status = SpearStatus::Severed;
        rec.cut = Some((height_m, speed));
        rec.part = Some((body, collider));
        rec.piece = Some((sc, mid));
        if carry {
            let platform = self.physics.bodies.get(self.platform).map_or(Pose::IDENTITY, |b| *b.position());
            rec.carry = Some(platform.inverse() * Pose::from_translation(mid));
        }
        self.events.push(Event::Cut { t_s: t, spear_id: s.id, caught: carry, height_m, blade_speed_m_per_s: speed });
    }

    fn track_parts(&mut self) {
        let t = self.time_s;
        let world_from_rig = self.world_from_rig(t);
        let rig_from_world = world_from_rig.inverse();
        let rig_v = self.world_velocity(t, DVec3::ZERO, DVec3::ZERO);
        let trays = self.robot.params.trays;
        for i in 0..self.spears.len() {
            let Some((body, collider)) = self.spears[i].part else { continue };
            if self.spears[i].carry.is_some() {
                continue;
            }
            let Some(b) = self.physics.bodies.get(body) else { continue };
            let com_world = b.translation();
            let v = b.linvel();
            let com = rig_from_world.transform_point3(com_world).as_dvec3();
            let Some(co) = self.physics.colliders.get(collider) else { continue };
            let aabb = co.compute_aabb();
            let bottom = rig_from_world.transform_point3(Vec3::new(com_world.x, com_world.y, aabb.mins.z)).as_dvec3().z;
            let in_tray_xy = trays.contains([com.x, com.y, trays.water_z_m]);
            let rel_speed = f64::from((v - rig_v).length());
            if !self.spears[i].in_water && in_tray_xy && bottom <= trays.water_z_m {
                self.spears[i].in_water = true;
                if let Some(bm) = self.physics.bodies.get_mut(body) {
                    bm.set_linear_damping(trays.water_damping_per_s as f32);
                    bm.set_angular_damping(trays.water_damping_per_s as f32);
                }
                if self.spears[i].landing.is_none() {
                    self.spears[i].landing = Some((t, true, rel_speed, com));
                    self.events.push(Event::Landing {
                        t_s: t,
                        spear_id: self.spears[i].spear.id,
                        in_tray: true,
                        speed_m_per_s: rel_speed,
                        position_m: com.to_array(),
                    });
                }
            }
            // Hard contacts (tray, walls, soil, other spears).
            // Impact speed relative to what was hit: the rig (trays, walls) moves, the
            // soil and standing spears do not, another part has its own velocity.
            let mut hard: Option<(u128, f64)> = None;
            for pair in self.physics.narrow_phase.contact_pairs_with(collider) {
                if pair.has_any_active_contact() {
                    let other = if pair.collider1 == collider { pair.collider2 } else { pair.collider1 };
                    hard = self.physics.colliders.get(other).map(|c| {
                        let kind = untag(c.user_data).0;
                        let other_v = match kind {
                            KIND_RIG => rig_v,
                            KIND_PART => c.parent().and_then(|h| self.physics.bodies.get(h)).map_or(Vec3::ZERO, |b| b.linvel()),
                            _ => Vec3::ZERO,
                        };
                        (kind, f64::from((v - other_v).length()))
                    });
                    break;
                }
            }
            if let Some((kind, speed)) = hard {
                if !self.spears[i].in_contact {
                    self.spears[i].max_impact_m_per_s = self.spears[i].max_impact_m_per_s.max(speed);
                    self.events.push(Event::Impact { t_s: t, spear_id: self.spears[i].spear.id, speed_m_per_s: speed });
                    if kind == KIND_GROUND && self.spears[i].landing.is_none() {
                        self.spears[i].landing = Some((t, false, speed, com));
                        self.events.push(Event::Landing {
                            t_s: t,
                            spear_id: self.spears[i].spear.id,
                            in_tray: false,
                            speed_m_per_s: speed,
                            position_m: com.to_array(),
                        });
                    }
                }
                self.spears[i].in_contact = true;
            } else {
                self.spears[i].in_contact = false;
            }
        }
    }

    /// Rig-frame centre of mass of a severed spear's part.
    #[must_use]
    pub fn part_position_rig(&self, i: usize) -> Option<DVec3> {
        let (body, _) = self.spears.get(i)?.part?;
        let b = self.physics.bodies.get(body)?;
        Some(self.world_from_rig(self.time_s).inverse().transform_point3(b.translation()).as_dvec3())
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
        WorldView { t_s: self.time_s, world_from_rig: self.world_from_rig(self.time_s), pieces, spears: &self.spears, platform_rig_m }
    }

    /// Whether any part is still carried.
    #[must_use]
    pub fn carrying(&self) -> bool {
        self.spears.iter().any(|s| s.carry.is_some())
    }
}
