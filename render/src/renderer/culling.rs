//! What a camera can see: the x range of the world in its frustum, and the instances
//! (sorted by x) within a range.

use glam::{Affine3A, Vec3};

use super::uniforms::FAR_M;
use crate::camera::Intrinsics;

/// How far beyond its base a spear can reach along x (fallen spears), metres.
pub(super) const SPEAR_REACH_M: f32 = 0.45;

/// Instances [a, b) whose sorted x lies within [lo, hi].
pub(super) fn index_range(xs: &[f32], lo: f32, hi: f32) -> (u32, u32) {
    let a = xs.partition_point(|&x| x < lo);
    let b = xs.partition_point(|&x| x <= hi);
    (u32::try_from(a).unwrap_or(0), u32::try_from(b).unwrap_or(0))
}

/// The x range of the world that a camera can see: its frustum corners cast onto the
/// ground, limited by the enclosure's walls when the cover is on.
pub(super) fn visible_x_range(
    world_from_rig: Affine3A,
    world_from_camera: Affine3A,
    k: &Intrinsics,
    w: u32,
    h: u32,
    e: &scenes::Enclosure,
    walls: bool,
) -> (f32, f32) {
    let c = world_from_camera.translation;
    let (mut lo, mut hi) = (c.x, c.x);
    for (u, v) in [(0.0, 0.0), (f64::from(w), 0.0), (0.0, f64::from(h)), (f64::from(w), f64::from(h))] {
        let dir_c = Vec3::new(((u - k.cx) / k.fx) as f32, ((v - k.cy) / k.fy) as f32, 1.0);
        let d = world_from_camera.transform_vector3(dir_c);
        let t = if d.z < -1e-3 { (c.z / -d.z).min(FAR_M) } else { FAR_M };
        let x = c.x + d.x * t;
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if walls {
        let rig_x = world_from_rig.translation.x;
        lo = lo.max(rig_x + e.x_range_m[0] - 0.1);
        hi = hi.min(rig_x + e.x_range_m[1] + 0.1);
    }
    (lo - 0.1, hi + 0.1)
}
