//! Multi-view geometry helpers on nalgebra types: undistortion, DLT triangulation,
//! cheirality selection among the four essential decompositions, the robust ground-plane
//! fit z = ax + by + c and the frame alignment T_G.

use nalgebra::{Matrix3, Matrix4, SMatrix, Vector2, Vector3};

/// A camera pose as camera_from_world (x_c = R x_w + t), the convention of the essential
/// matrix (x2ᵀ E x1 = 0 with x2 = R x1 + t) and of kornia's `Pose3d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CamFromWorld {
    /// Rotation world → camera.
    pub r: Matrix3<f64>,
    /// Translation world → camera (m).
    pub t: Vector3<f64>,
}

impl CamFromWorld {
    /// From a 4x4 world_from_camera (e.g. `rig_from_camera`).
    pub fn from_world_from_camera(m: &Matrix4<f64>) -> Self {
        let r_wc = m.fixed_view::<3, 3>(0, 0).into_owned();
        let c = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        let r = r_wc.transpose();
        Self { r, t: -(r * c) }
    }

    /// The 4x4 world_from_camera.
    pub fn world_from_camera(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        let r_wc = self.r.transpose();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_wc);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.centre());
        m
    }

    /// Camera centre in the world frame.
    pub fn centre(&self) -> Vector3<f64> {
        -(self.r.transpose() * self.t)
    }

    /// Point in camera coordinates.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }
}

/// Inverts the Brown–Conrady model on normalised coordinates by fixed-point iteration
/// (OpenCV `undistortPoints`' scheme, 20 iterations: exact to < 1e-10 for the mild lenses
/// of the rig).
pub fn undistort_normalised(d: &crate::calib::Distortion, xd: f64, yd: f64) -> (f64, f64) {
    if d.is_zero() {
        return (xd, yd);
    }
    let (mut x, mut y) = (xd, yd);
    for _ in 0..20 {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
        let dx = 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
        let dy = d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
        x = (xd - dx) / radial;
        y = (yd - dy) / radial;
    }
    (x, y)
}

/// Linear (DLT) triangulation from two or more views in normalised coordinates: the
/// smallest right singular vector of the stacked rows x P₃ − P₁, y P₃ − P₂.
pub fn triangulate(poses: &[CamFromWorld], obs: &[(usize, Vector2<f64>)]) -> Option<Vector3<f64>> {
    if obs.len() < 2 {
        return None;
    }
    let mut ata = SMatrix::<f64, 4, 4>::zeros();
    for (cam, x) in obs {
        let p = &poses[*cam];
        let row = |k: usize| nalgebra::RowVector4::new(p.r[(k, 0)], p.r[(k, 1)], p.r[(k, 2)], p.t[k]);
        let (p1, p2, p3) = (row(0), row(1), row(2));
        for a in [p3 * x.x - p1, p3 * x.y - p2] {
            ata += a.transpose() * a;
        }
    }
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(imin);
    if v[3].abs() < 1e-12 {
        return None;
    }
    let p = Vector3::new(v[0] / v[3], v[1] / v[3], v[2] / v[3]);
    p.iter().all(|c| c.is_finite()).then_some(p)
}

/// Reprojection residual (normalised units) of a point in one view, or None behind the camera.
pub fn residual(pose: &CamFromWorld, p: &Vector3<f64>, x: &Vector2<f64>) -> Option<Vector2<f64>> {
    let q = pose.apply(p);
    (q.z > 1e-9).then(|| Vector2::new(q.x / q.z - x.x, q.y / q.z - x.y))
}

/// Among the four (R, t) of an essential matrix, the one putting most correspondences in
/// front of both cameras (cheirality); returns it with its count.
pub fn select_by_cheirality(
    candidates: &[(Matrix3<f64>, Vector3<f64>); 4],
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) -> (Matrix3<f64>, Vector3<f64>, usize) {
    let first = CamFromWorld { r: Matrix3::identity(), t: Vector3::zeros() };
    let mut best = (candidates[0].0, candidates[0].1, 0usize);
    for (r, t) in candidates {
        let second = CamFromWorld { r: *r, t: *t };
        let poses = [first, second];
        let count = x1
            .iter()
            .zip(x2)
            .filter(|(a, b)| triangulate(&poses, &[(0, **a), (1, **b)]).is_some_and(|p| p.z > 0.0 && second.apply(&p).z > 0.0))
            .count();
        if count > best.2 {
            best = (*r, *t, count);
        }
    }
    best
}

/// Angle of a rotation matrix (rad), from atan2(‖vee(R − Rᵀ)‖ / 2, (tr R − 1) / 2): accurate
/// near zero, where acos of the trace alone loses half the digits.
pub fn rotation_angle_rad(r: &Matrix3<f64>) -> f64 {
    let s = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]).norm() / 2.0;
    s.atan2((r.trace() - 1.0) / 2.0)
}

/// The rotation nearest to `m` in the Frobenius norm (U Vᵀ of its SVD, det +1): kornia's
/// solvers return rotations orthonormal only to f32 precision.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => {
            let d = (u * v_t).determinant().signum();
            u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t
        }
        _ => *m,
    }
}

/// Deterministic xorshift64* for the plane RANSAC (no RNG crate in the pipeline's dependencies).
pub struct XorShift(pub u64);

impl XorShift {
    /// Next value in [0, n).
    pub fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 33) as usize % n.max(1)
    }
}

/// A plane z = a x + b y + c.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Slope in x.
    pub a: f64,
    /// Slope in y.
    pub b: f64,
    /// Height at x = y = 0 (m).
    pub c: f64,
    /// Points within the inlier distance of the final plane.
    pub inliers: usize,
}

impl PlaneFit {
    /// Unit normal (−a, −b, 1)/‖·‖, pointing up.
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::new(-self.a, -self.b, 1.0).normalize()
    }

    /// Perpendicular distance of a point (m).
    pub fn distance_m(&self, p: &Vector3<f64>) -> f64 {
        (p.z - self.a * p.x - self.b * p.y - self.c).abs() / (1.0 + self.a * self.a + self.b * self.b).sqrt()
    }
}

fn least_squares_plane(points: &[Vector3<f64>], idx: &[usize]) -> Option<(f64, f64, f64)> {
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for &i in idx {
        let p = points[i];
        let row = Vector3::new(p.x, p.y, 1.0);
        ata += row * row.transpose();
        atb += row * p.z;
    }
    let s = ata.lu().solve(&atb)?;
    Some((s[0], s[1], s[2]))
}

/// RANSAC over 3-point samples (inlier distance `inlier_m`), then least squares
/// z = ax + by + c on the inliers, twice (re-selecting inliers after the first refit).
pub fn fit_ground_plane(points: &[Vector3<f64>], inlier_m: f64, iterations: usize, seed: u64) -> Option<PlaneFit> {
    let n = points.len();
    if n < 3 {
        return None;
    }
    let mut rng = XorShift(seed | 1);
    let mut best: Option<(usize, (f64, f64, f64))> = None;
    for _ in 0..iterations {
        let (i, j, k) = (rng.below(n), rng.below(n), rng.below(n));
        if i == j || j == k || i == k {
            continue;
        }
        let Some(abc) = least_squares_plane(points, &[i, j, k]) else { continue };
        let plane = PlaneFit { a: abc.0, b: abc.1, c: abc.2, inliers: 0 };
        let count = points.iter().filter(|p| plane.distance_m(p) < inlier_m).count();
        if best.is_none_or(|(c, _)| count > c) {
            best = Some((count, abc));
        }
    }
    let (_, mut abc) = best?;
    let mut inliers = 0;
    for _ in 0..2 {
        let plane = PlaneFit { a: abc.0, b: abc.1, c: abc.2, inliers: 0 };
        let idx: Vec<usize> = (0..n).filter(|&i| plane.distance_m(&points[i]) < inlier_m).collect();
        if idx.len() < 3 {
            return None;
        }
        inliers = idx.len();
        abc = least_squares_plane(points, &idx)?;
    }
    Some(PlaneFit { a: abc.0, b: abc.1, c: abc.2, inliers })
}

/// The smallest rotation taking unit vector `from` to unit vector `to` (Rodrigues).
pub fn rotation_between(from: &Vector3<f64>, to: &Vector3<f64>) -> Matrix3<f64> {
    let v = from.cross(to);
    let c = from.dot(to);
    let s = v.norm();
    if s < 1e-15 {
        return Matrix3::identity();
    }
    let k = v / s;
    let kx = k.cross_matrix();
    Matrix3::identity() + kx * s + kx * kx * (1.0 - c)
}

/// 2D rigid fit (yaw about z and an x, y shift) taking points `from` onto `to` in least squares.
pub fn fit_yaw_shift(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> (f64, Vector2<f64>) {
    let n = from.len().max(1) as f64;
    let mf = from.iter().sum::<Vector2<f64>>() / n;
    let mt = to.iter().sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (f, t) in from.iter().zip(to) {
        let (a, b) = (f - mf, t - mt);
        sxx += a.x * b.x + a.y * b.y;
        sxy += a.x * b.y - a.y * b.x;
    }
    let yaw = sxy.atan2(sxx);
    let (s, c) = yaw.sin_cos();
    let rotated = Vector2::new(c * mf.x - s * mf.y, s * mf.x + c * mf.y);
    (yaw, mt - rotated)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn undistortion_inverts_distortion() {
        let d = crate::calib::Distortion { k1: -0.12, k2: 0.03, p1: 0.001, p2: -0.0005, k3: 0.0 };
        for &(x, y) in &[(0.3, -0.2), (-0.45, 0.35), (0.0, 0.0), (0.1, 0.5)] {
            let (xd, yd) = d.apply(x, y);
            let (xu, yu) = undistort_normalised(&d, xd, yd);
            assert!((xu - x).abs() < 1e-9 && (yu - y).abs() < 1e-9, "{x} {y} -> {xu} {yu}");
        }
    }

    #[test]
    fn plane_fit_rejects_off_plane_points() {
        let mut pts = Vec::new();
        let mut rng = XorShift(7);
        for _ in 0..300 {
            let x = rng.below(1000) as f64 / 1000.0 - 0.5;
            let y = rng.below(1000) as f64 / 1000.0 - 0.5;
            pts.push(Vector3::new(x, y, 0.02 * x - 0.01 * y + 0.3));
        }
        for _ in 0..60 {
            let x = rng.below(1000) as f64 / 1000.0 - 0.5;
            pts.push(Vector3::new(x, 0.1, 0.4 + rng.below(100) as f64 / 500.0));
        }
        let p = fit_ground_plane(&pts, 0.003, 200, 1).unwrap();
        assert!((p.a - 0.02).abs() < 1e-9 && (p.b + 0.01).abs() < 1e-9 && (p.c - 0.3).abs() < 1e-9, "{p:?}");
        assert_eq!(p.inliers, 300);
    }

    #[test]
    fn yaw_shift_recovers_a_rigid_motion() {
        let from = [Vector2::new(0.0, 0.3), Vector2::new(0.0, 0.0), Vector2::new(0.1, -0.3)];
        let (s, c) = 0.05f64.sin_cos();
        let to: Vec<Vector2<f64>> = from.iter().map(|p| Vector2::new(c * p.x - s * p.y + 0.01, s * p.x + c * p.y - 0.02)).collect();
        let (yaw, shift) = fit_yaw_shift(&from, &to);
        assert!((yaw - 0.05).abs() < 1e-12 && (shift - Vector2::new(0.01, -0.02)).norm() < 1e-12);
    }
}
