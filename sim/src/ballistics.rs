//! Analytic ballistics of a released spear (no drag: a 2 dm spear at 2–4 m/s loses
//! well under a millimetre to air drag over a 0.2 s flight).
//!
//! All functions work in any frame that moves at constant velocity relative to the
//! ground, with gravity along -z: the rig frame of a tractor at constant speed.

use glam::DVec3;

use crate::robot::GRAVITY_M_PER_S2;

/// Position after `t_s` seconds of free flight from `p0` with velocity `v0`.
#[must_use]
pub fn position_at(p0: DVec3, v0: DVec3, t_s: f64) -> DVec3 {
    p0 + v0 * t_s - DVec3::Z * (0.5 * GRAVITY_M_PER_S2 * t_s * t_s)
}

/// The release velocity that carries a body from `p0` to `p1` in `flight_s` seconds.
#[must_use]
pub fn velocity_to_hit(p0: DVec3, p1: DVec3, flight_s: f64) -> DVec3 {
    let t = flight_s.max(1e-6);
    (p1 - p0) / t + DVec3::Z * (0.5 * GRAVITY_M_PER_S2 * t)
}

/// Time at which the body, descending, passes height `z_m`, if it ever does.
#[must_use]
pub fn time_to_descend_to(p0: DVec3, v0: DVec3, z_m: f64) -> Option<f64> {
    // z0 + vz t - g t²/2 = z  →  (g/2) t² - vz t + (z - z0) = 0, the later root.
    let a = 0.5 * GRAVITY_M_PER_S2;
    let disc = v0.z * v0.z - 4.0 * a * (z_m - p0.z);
    if disc < 0.0 {
        return None;
    }
    let t = (v0.z + disc.sqrt()) / (2.0 * a);
    (t.is_finite() && t >= 0.0).then_some(t)
}

/// Where the body descends through height `z_m`: (time, position, velocity).
#[must_use]
pub fn landing(p0: DVec3, v0: DVec3, z_m: f64) -> Option<(f64, DVec3, DVec3)> {
    let t = time_to_descend_to(p0, v0, z_m)?;
    Some((t, position_at(p0, v0, t), v0 - DVec3::Z * (GRAVITY_M_PER_S2 * t)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_solved_velocity_lands_on_the_target() {
        let p0 = DVec3::new(-0.6, 0.3, 0.35);
        let p1 = DVec3::new(-0.6, 0.6, 0.22);
        let v = velocity_to_hit(p0, p1, 0.2);
        let (t, p, _) = landing(p0, v, p1.z).unwrap_or_else(|| panic!("no landing"));
        assert!((t - 0.2).abs() < 1e-12);
        assert!((p - p1).length() < 1e-12);
    }

    #[test]
    fn a_body_thrown_below_a_height_never_descends_through_it() {
        assert!(time_to_descend_to(DVec3::ZERO, DVec3::Z, 1.0).is_none());
    }
}
