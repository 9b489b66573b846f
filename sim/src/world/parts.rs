//! Free parts after the cut: entry into a tray's water (a large damping stands in for
//! the water), hard impacts and the landing, in the tray or on the bed.

use glam::{DVec3, Vec3};
use rapier3d::prelude::*;

use super::{HarvesterWorld, KIND_GROUND, KIND_PART, KIND_RIG, untag};
use crate::event::Event;

impl HarvesterWorld {
    /// Follows every free part: its entry into a tray's water (damping, landing) and
    /// its hard impacts (the landing on the soil among them).
    pub(super) fn track_parts(&mut self) {
        let t = self.time_s;
        let world_from_rig = self.world_from_rig(t);
        let rig_from_world = world_from_rig.inverse();
        let rig_v = self.world_velocity(t, DVec3::ZERO, DVec3::ZERO);
        let all_trays: Vec<crate::robot_params::TrayParams> = self.tools.iter().map(|tool| tool.robot.params.trays).collect();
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
            // The tray (of any robot) the part is over, else the first robot's.
            let trays = *all_trays.iter().find(|tr| tr.contains([com.x, com.y, tr.water_z_m])).unwrap_or(&all_trays[0]);
            let in_tray_xy = trays.contains([com.x, com.y, trays.water_z_m]);
            let rel_speed = f64::from((v - rig_v).length());
            if !self.spears[i].in_water && in_tray_xy && bottom <= trays.water_z_m {
                self.spears[i].in_water = true;
                if let Some(bm) = self.physics.bodies.get_mut(body) {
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
            // The water moves with the tray: it drags the part towards the rig's
            // velocity, not towards rest in the world (rapier's damping would, and at
            // 2 m/s press every floating spear against the tray's rear wall).
            if self.spears[i].in_water
                && let Some(bm) = self.physics.bodies.get_mut(body)
            {
                let keep = (-trays.water_damping_per_s * self.dt_s).exp() as f32;
                bm.set_linvel(rig_v + (v - rig_v) * keep, true);
            }
            // Hard contacts (tray, walls, soil, other spears).
            // Impact speed relative to what was hit: the rig (trays, walls) moves, the
            // soil and standing spears do not, another part has its own velocity.
            if let Some((kind, speed)) = self.hard_contact(collider, v, rig_v) {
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

    /// The first active contact of a part's `collider` moving at `v` (world frame):
    /// the kind of what it touches and the relative speed, m/s. `rig_v` is the rig's
    /// velocity (trays and walls move with it).
    fn hard_contact(&self, collider: ColliderHandle, v: Vec3, rig_v: Vec3) -> Option<(u128, f64)> {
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
        hard
    }
}
