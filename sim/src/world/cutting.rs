//! The tool at work: releasing the carried part, the blade's and glove's contacts
//! with standing spears and the soil, and severing a spear into a stump and a part.

use glam::Vec3;
use rapier3d::prelude::*;

use super::{
    G_GROUND, G_PART, G_RIG, G_STANDING, HarvesterWorld, KIND_GROUND, KIND_PART, KIND_SPEAR, SpearStatus, capsule, groups, tag, untag,
};
use crate::event::{Event, ToolPart};
use crate::swing::SPEAR_DENSITY_KG_PER_M3;
use crate::trajectory::MotionState;

impl HarvesterWorld {
    /// Lets go of every part robot `k` carries with its platform's velocity and records
    /// the predicted landing.
    pub(super) fn release_all(&mut self, k: usize, state: &MotionState) {
        let t = self.time_s;
        let v_world = self.world_velocity(t, state.position_m, state.velocity_m_per_s);
        let rig_from_world = self.world_from_rig(t).inverse();
        for i in 0..self.spears.len() {
            let Some((body, _)) = self.spears[i].part else { continue };
            if self.spears[i].cut_by != Some(k) || self.spears[i].carry.take().is_none() {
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
            let z_land = self.tools[k].robot.params.trays.water_z_m + half;
            let predicted = crate::ballistics::landing(com_rig, v_rig, z_land).map_or(com_rig, |l| l.1);
            self.events.push(Event::Release { t_s: t, spear_id: self.spears[i].spear.id, predicted_landing_m: predicted.to_array() });
        }
    }

    /// Handles robot `k`'s tool contacts after a step: soil contact, collateral
    /// contacts, severing or bending what the blade meets.
    pub(super) fn tool_contacts(&mut self, k: usize, target_index: Option<usize>, carrying: bool) {
        let t = self.time_s;
        let tool = &self.tools[k];
        let blade_world = self.physics.colliders.get(tool.blade).map_or(tool.prev_blade_world, |c| c.translation());
        let blade_v = (blade_world - tool.prev_blade_world) / self.dt_s as f32;
        let (touches, soil) = self.tool_touches(k);
        let threshold = self.tools[k].robot.params.cut.speed_threshold_m_per_s;
        let was_on_soil = std::mem::replace(&mut self.tools[k].blade_on_soil, soil);
        self.tools[k].prev_blade_world = blade_world;
        if soil && !was_on_soil {
            self.events.push(Event::SoilContact { t_s: t, target_id: target_index.map(|i| self.spears[i].spear.id) });
            if let Some(i) = target_index {
                self.spears[i].soil_contact = true;
            }
        }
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
                if speed >= threshold {
                    self.sever(i, height, speed, is_target && carrying, k);
                } else if status == SpearStatus::Standing {
                    self.spears[i].status = SpearStatus::Bent;
                    self.events.push(Event::Damage { t_s: t, spear_id: self.spears[i].spear.id, blade_speed_m_per_s: speed });
                }
            }
        }
    }

    /// The standing spears robot `k`'s tool intersects, each once (by spear index, the
    /// blade before the glove), and whether the blade intersects the soil.
    fn tool_touches(&self, k: usize) -> (Vec<(usize, ToolPart)>, bool) {
        let mut touches: Vec<(usize, ToolPart)> = Vec::new();
        let mut soil = false;
        let t = &self.tools[k];
        for (tool, part) in [(t.blade, ToolPart::Blade), (t.glove, ToolPart::Glove)] {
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
        (touches, soil)
    }

    /// Severs spear `i` at `height_m` above its base with robot `k`'s blade: shortens its
    /// collider to the stump and makes its upper part a body of its own, kinematic if
    /// the glove `carry`s it.
    fn sever(&mut self, i: usize, height_m: f64, speed: f64, carry: bool, k: usize) {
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
        rec.cut_by = Some(k);
        if carry {
            let platform = self.physics.bodies.get(self.tools[k].platform).map_or(Pose::IDENTITY, |b| *b.position());
            rec.carry = Some(platform.inverse() * Pose::from_translation(mid));
        }
        self.events.push(Event::Cut { t_s: t, spear_id: s.id, caught: carry, height_m, blade_speed_m_per_s: speed, robot: k });
    }
}
