//! Building the harvester's world: the rapier settings, the soil and standing spears on
//! one fixed body, the enclosure with its trays, and the robot's platform with the blade
//! and glove sensors, inserted in that order (rapier's handles, and with them the
//! simulation, depend on it).

use glam::{Affine3A, Quat, Vec3};
use rapier3d::prelude::*;

use super::{
    G_GROUND, G_PART, G_RIG, G_STANDING, G_TOOL, HarvesterWorld, KIND_BLADE, KIND_GLOVE, KIND_GROUND, KIND_RIG, KIND_SPEAR, PhysicsParams,
    SpearSim, SpearStatus, Tool, capsule, groups, pose_of, tag,
};
use crate::robot::Robot;
use crate::robot_params::{ToolParams, TrayParams};
use crate::trajectory::MotionState;

/// The robot's platform body with its tool's sensor colliders.
struct ToolHandles {
    platform: RigidBodyHandle,
    blade: ColliderHandle,
    glove: ColliderHandle,
    /// The blade's world position at the start.
    blade_world: Vec3,
}

impl HarvesterWorld {
    /// Builds the world for a bed with one robot, at rest at `start` (platform, rig
    /// frame).
    #[must_use]
    pub fn new(
        bed: &scenes::Bed,
        tractor: &scenes::TractorParams,
        robot: &Robot,
        physics_params: &PhysicsParams,
        start: &MotionState,
    ) -> Self {
        Self::with_robots(bed, tractor, &[(*robot, *start)], physics_params)
    }

    /// Builds the world for a bed with `robots`, each at rest at its start (platform,
    /// rig frame), each over its own trays.
    #[must_use]
    pub fn with_robots(
        bed: &scenes::Bed,
        tractor: &scenes::TractorParams,
        robots: &[(Robot, MotionState)],
        physics_params: &PhysicsParams,
    ) -> Self {
        let (mut physics, rate) = physics_world(physics_params);

        // Soil and standing spears on one fixed body.
        let bed_body = physics.insert_body(RigidBodyBuilder::fixed());
        insert_soil(&mut physics, bed_body, &bed.soil);
        let spears = insert_standing_spears(&mut physics, bed_body, &bed.spears);

        // The enclosure with every robot's trays and the side walls (rig frame geometry).
        let world_from_rig = tractor.world_from_rig(0.0);
        let trays: Vec<TrayParams> = robots.iter().map(|(r, _)| r.params.trays).collect();
        let rig = insert_enclosure(&mut physics, &world_from_rig, &trays);

        // Each robot's platform with the blade and glove sensors.
        let tools = robots
            .iter()
            .enumerate()
            .map(|(k, (robot, start))| {
                let h = insert_tool(&mut physics, &world_from_rig, start, &robot.params.tool, k);
                Tool {
                    robot: *robot,
                    platform: h.platform,
                    blade: h.blade,
                    glove: h.glove,
                    prev_blade_world: h.blade_world,
                    blade_on_soil: false,
                }
            })
            .collect();
        Self {
            physics,
            tools,
            tractor: *tractor,
            rig_path: tractor.initial_path(),
            rig,
            spears,
            time_s: 0.0,
            steps: 0,
            dt_s: 1.0 / rate,
            events: Vec::new(),
        }
    }
}

/// An empty rapier world with gravity and the integration settings; also the physics
/// rate, Hz (1000 where the configured one is unusable).
fn physics_world(physics_params: &PhysicsParams) -> (PhysicsWorld, f64) {
    let mut physics = PhysicsWorld::new();
    physics.gravity = Vec3::new(0.0, 0.0, -crate::robot::GRAVITY_M_PER_S2 as f32);
    let rate = if physics_params.rate_hz.is_finite() && physics_params.rate_hz >= 100.0 { physics_params.rate_hz } else { 1000.0 };
    physics.integration_parameters.dt = (1.0 / rate) as f32;
    physics.integration_parameters.length_unit = physics_params.length_unit_m as f32;
    physics.integration_parameters.num_solver_iterations = physics_params.solver_iterations.max(1);
    (physics, rate)
}

/// The soil as a heightfield collider on the bed's fixed body (none for a grid of
/// fewer than two nodes a side).
fn insert_soil(physics: &mut PhysicsWorld, bed_body: RigidBodyHandle, hf: &scenes::Heightfield) {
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
            ColliderBuilder::new(shape).position(pose).collision_groups(groups(G_GROUND, G_PART | G_TOOL)).user_data(tag(KIND_GROUND, 0)),
            Some(bed_body),
        );
    }
}

/// One capsule collider per spear on the bed's fixed body, and the spears' records.
fn insert_standing_spears(physics: &mut PhysicsWorld, bed_body: RigidBodyHandle, bed_spears: &[scenes::Spear]) -> Vec<SpearSim> {
    let mut spears = Vec::with_capacity(bed_spears.len());
    for (i, s) in bed_spears.iter().enumerate() {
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
            cut_by: None,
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
    spears
}

/// The enclosure's kinematic body at `world_from_rig` with each robot's two trays
/// (floor and four walls each) and the side wall above the trays.
fn insert_enclosure(physics: &mut PhysicsWorld, world_from_rig: &Affine3A, trays: &[TrayParams]) -> RigidBodyHandle {
    let rig = physics.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose_of(world_from_rig)));
    // The side walls reach from the front of the enclosure to behind the last trays.
    let rear = trays.iter().map(|t| t.x_range_m[0] as f32).fold(-1.2_f32, f32::min);
    for (k, t) in trays.iter().enumerate() {
        insert_trays(physics, rig, t, (k == 0).then_some(rear));
    }
    rig
}

/// One robot's pair of trays on the enclosure's body `rig`, and with `walls_rear_x`
/// the enclosure's side walls from x = 1.2 m back to it.
fn insert_trays(physics: &mut PhysicsWorld, rig: RigidBodyHandle, t: &TrayParams, walls_rear_x: Option<f32>) {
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
        let mut boxes = vec![
            (Vec3::new(cx, cy, zf - wall), Vec3::new(hx, hy, wall)),
            (Vec3::new(cx, side * yi, zf + hz), Vec3::new(hx, wall, hz)),
            (Vec3::new(cx, side * yo, zf + hz), Vec3::new(hx, wall, hz)),
            (Vec3::new(x0, cy, zf + hz), Vec3::new(wall, hy, hz)),
            (Vec3::new(x1, cy, zf + hz), Vec3::new(wall, hy, hz)),
        ];
        // Enclosure side wall above the trays (centred at 0 with a 1.2 m half length
        // for one robot).
        if let Some(rear) = walls_rear_x {
            boxes.push((Vec3::new(0.5 * (1.2 + rear), side * 0.71, 0.6), Vec3::new(0.5 * (1.2 - rear), wall, 0.6)));
        }
        for (c, h) in boxes {
            physics.insert_collider(
                ColliderBuilder::cuboid(h.x, h.y, h.z).translation(c).collision_groups(groups(G_RIG, G_PART)).user_data(tag(KIND_RIG, 0)),
                Some(rig),
            );
        }
    }
}

/// The platform's kinematic body at `start` with the blade and the glove above it as
/// sensors that see standing spears and the soil.
fn insert_tool(physics: &mut PhysicsWorld, world_from_rig: &Affine3A, start: &MotionState, tool: &ToolParams, k: usize) -> ToolHandles {
    let platform_world = HarvesterWorld::platform_pose(world_from_rig, start.position_m);
    let platform = physics.insert_body(RigidBodyBuilder::kinematic_position_based().pose(platform_world));
    let b = tool.blade_half_extents_m.map(|v| v as f32);
    let g = tool.glove_half_extents_m.map(|v| v as f32);
    let len = tool.length_m as f32;
    let sensor = |hx: f32, hy: f32, hz: f32, z: f32, kind: u128| {
        ColliderBuilder::cuboid(hx, hy, hz)
            .translation(Vec3::new(0.0, 0.0, z))
            .sensor(true)
            .active_collision_types(ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED)
            .collision_groups(groups(G_TOOL, G_STANDING | G_GROUND))
            .user_data(tag(kind, k))
    };
    let blade = physics.insert_collider(sensor(b[0], b[1], b[2], -len, KIND_BLADE), Some(platform));
    let glove = physics.insert_collider(sensor(g[0], g[1], g[2], -len + b[2] + g[2], KIND_GLOVE), Some(platform));
    let blade_world = platform_world.transform_point(Vec3::new(0.0, 0.0, -len));
    ToolHandles { platform, blade, glove, blade_world }
}
