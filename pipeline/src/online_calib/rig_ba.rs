//! Bundle adjustment of a rigid camera rig over several timesteps (Algorithm 1's 2N views
//! in one adjustment): camera c at timestep k maps a world point p to
//! `y = T_c · (M_k · p)`, where `T_c` (camera from rig) is shared by every timestep and
//! `M_k` (rig at k from world) is the rig's motion. `T_0` and `M_0` are held fixed (the
//! gauge); the scale stays free and is fixed afterwards from the bar baseline.
//!
//! Hand-written (nalgebra), because kornia-3d's `bundle_adjust_schur` adjusts every view's
//! pose independently and cannot share the three mounts between timesteps; the rig
//! constraint is what turns more timesteps into a better calibration instead of more
//! independent ones. The problem is small (6 × (cameras + timesteps − 2) ≤ 60 pose
//! parameters, a few thousand points), so the reduced camera system is dense: per
//! Levenberg–Marquardt iteration, the points are eliminated by their 3 × 3 blocks (Schur
//! complement), the pose step is a dense Cholesky solve and the points are back-substituted.
//! Each point's point–pose blocks are kept only for the poses that see it, and the build
//! and the elimination run in parallel over fixed chunks of points whose partial sums are
//! added in order (the result does not depend on the thread count).
//! The loss is Huber on the residual's norm (iteratively reweighted); increments are
//! left-multiplied: `R ← exp([ω]×) R`, `t ← exp([ω]×) t + v`.

use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, SMatrix, Vector2, Vector3};

use super::geometry::CamFromWorld;

/// One observation: `point` seen by `camera` at `timestep`, in undistorted normalised
/// coordinates (x/z, y/z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigObservation {
    /// Camera index (into the mounts).
    pub camera: usize,
    /// Timestep index (into the motions).
    pub timestep: usize,
    /// Point index.
    pub point: usize,
    /// Undistorted normalised image coordinates.
    pub x: Vector2<f64>,
}

/// Parameters of [`adjust`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigBaParams {
    /// Huber knee (normalised units).
    pub huber: f64,
    /// Levenberg–Marquardt iterations.
    pub max_iterations: usize,
    /// Stop when the cost decreases by less than this fraction.
    pub cost_tolerance: f64,
}

/// The composed view pose camera-from-world of camera `c` at timestep `k`.
#[must_use]
pub fn view_pose(mount: &CamFromWorld, motion: &CamFromWorld) -> CamFromWorld {
    CamFromWorld { r: mount.r * motion.r, t: mount.r * motion.t + mount.t }
}

fn huber_rho(sq: f64, k: f64) -> f64 {
    let n = sq.sqrt();
    if n <= k { sq } else { 2.0 * k * n - k * k }
}

fn cost(mounts: &[CamFromWorld], motions: &[CamFromWorld], points: &[Vector3<f64>], obs: &[RigObservation], k: f64) -> f64 {
    obs.iter()
        .map(|o| {
            let y = view_pose(&mounts[o.camera], &motions[o.timestep]).apply(&points[o.point]);
            if y.z <= 1e-9 {
                return 1.0; // behind the camera: a large, finite penalty
            }
            huber_rho((Vector2::new(y.x / y.z, y.y / y.z) - o.x).norm_squared(), k)
        })
        .sum()
}

fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    nalgebra::Rotation3::new(*w).into_inner()
}

fn apply_step(p: &CamFromWorld, d: &[f64]) -> CamFromWorld {
    let v = Vector3::new(d[0], d[1], d[2]);
    let r = exp_so3(&Vector3::new(d[3], d[4], d[5]));
    CamFromWorld { r: super::geometry::nearest_rotation(&(r * p.r)), t: r * p.t + v }
}

/// Adjusts the free mounts (`mounts[1..]`), motions (`motions[1..]`) and every point in
/// place; returns the iterations run. Observations behind a camera add a constant and no
/// gradient. Points without observations stay where they are.
///
/// # Errors
/// A message when the reduced system is not positive definite at any damping or the
/// result is not finite.
pub fn adjust(
    mounts: &mut [CamFromWorld],
    motions: &mut [CamFromWorld],
    points: &mut [Vector3<f64>],
    obs: &[RigObservation],
    params: &RigBaParams,
) -> Result<usize, String> {
    let (nc, nk) = (mounts.len(), motions.len());
    if nc == 0 || nk == 0 {
        return Err("no cameras or no timesteps".into());
    }
    if let Some(o) = obs.iter().find(|o| o.camera >= nc || o.timestep >= nk || o.point >= points.len()) {
        return Err(format!("observation {o:?} out of range"));
    }
    let layout = Layout { nc, np: 6 * (nc - 1 + nk - 1) };
    let mut by_point: Vec<Vec<usize>> = vec![Vec::new(); points.len()];
    for (i, o) in obs.iter().enumerate() {
        by_point[o.point].push(i);
    }
    let k = params.huber;
    // The scale gauge: the distance between the first and the last mount's centres.
    let gauge_m = baseline(mounts);
    let mut current = cost(mounts, motions, points, obs, k);
    let mut lambda = 1e-4;
    let mut iterations = 0;
    let mut eq = NormalEquations::new(layout.np, points.len());
    for _ in 0..params.max_iterations {
        iterations += 1;
        eq.build(mounts, motions, points, obs, &by_point, k, &layout);
        // Levenberg–Marquardt: damp, reduce, solve; retry with more damping until the
        // cost decreases.
        let mut accepted = false;
        for _ in 0..10 {
            let Some((dp, v_inv)) = eq.solve(lambda) else {
                lambda *= 10.0;
                continue;
            };
            let (new_mounts, new_motions, new_points) = eq.stepped(mounts, motions, points, &dp, &v_inv, &layout);
            let new_cost = cost(&new_mounts, &new_motions, &new_points, obs, k);
            if new_cost.is_finite() && new_cost < current {
                mounts.copy_from_slice(&new_mounts);
                motions.copy_from_slice(&new_motions);
                points.copy_from_slice(&new_points);
                hold_scale(mounts, motions, points, gauge_m);
                let decrease = (current - new_cost) / current.max(1e-300);
                current = new_cost;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                if decrease < params.cost_tolerance {
                    return finite(mounts, motions, points).map(|()| iterations);
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break; // at the minimum within the damping range
        }
    }
    finite(mounts, motions, points).map(|()| iterations)
}

/// Where the free pose blocks sit among the `np` pose parameters: mounts 1.. first, then
/// motions 1.. (mount 0 and motion 0 are the gauge).
struct Layout {
    /// Cameras (mounts).
    nc: usize,
    /// Free pose parameters, 6 per free mount and motion.
    np: usize,
}

impl Layout {
    /// Column of mount `c`'s block, `None` for the fixed mount 0.
    fn mount_col(&self, c: usize) -> Option<usize> {
        (c > 0).then(|| 6 * (c - 1))
    }

    /// Column of motion `k`'s block, `None` for the fixed motion 0.
    fn motion_col(&self, k: usize) -> Option<usize> {
        (k > 0).then(|| 6 * (self.nc - 1) + 6 * (k - 1))
    }
}

/// Points per task of the normal equations' build and reduction. The tasks' partial sums
/// are added in task order, so the result does not depend on the number of threads.
const POINTS_PER_TASK: usize = 256;

/// A 6-parameter pose block's contribution to one point's W (3 × 6), by its column.
type WBlock = (usize, SMatrix<f64, 3, 6>);

/// One point's part of the normal equations: its 3 × 3 block V, its gradient and its
/// point–pose blocks Wᵀ, only for the free poses that see it (a point seen by few views
/// touches few of the reduced system's blocks), sorted by column.
#[derive(Clone, Default)]
struct PointBlock {
    v: Matrix3<f64>,
    g: Vector3<f64>,
    w: Vec<WBlock>,
}

impl PointBlock {
    /// The block of column `col`, added (zero) when missing.
    fn w_mut(&mut self, col: usize) -> &mut SMatrix<f64, 3, 6> {
        let at = match self.w.binary_search_by_key(&col, |b| b.0) {
            Ok(i) => i,
            Err(i) => {
                self.w.insert(i, (col, SMatrix::zeros()));
                i
            }
        };
        &mut self.w[at].1
    }
}

/// The Huber-reweighted normal equations at the current estimate, allocated once per
/// adjustment and refilled per iteration: the pose block `hpp`, its gradient `gp` and
/// every point's [`PointBlock`]. Built and reduced in parallel over fixed chunks of points.
struct NormalEquations {
    hpp: DMatrix<f64>,
    gp: DVector<f64>,
    points: Vec<PointBlock>,
}

/// What one chunk of points adds to the pose block and its gradient.
struct PosePart {
    h: DMatrix<f64>,
    g: DVector<f64>,
}

impl PosePart {
    fn zeros(np: usize) -> Self {
        Self { h: DMatrix::zeros(np, np), g: DVector::zeros(np) }
    }
}

impl NormalEquations {
    fn new(np: usize, n_points: usize) -> Self {
        Self { hpp: DMatrix::<f64>::zeros(np, np), gp: DVector::<f64>::zeros(np), points: vec![PointBlock::default(); n_points] }
    }

    /// Clears and accumulates the equations of every observation (point by point).
    #[allow(clippy::too_many_arguments)]
    fn build(
        &mut self,
        mounts: &[CamFromWorld],
        motions: &[CamFromWorld],
        points: &[Vector3<f64>],
        obs: &[RigObservation],
        by_point: &[Vec<usize>],
        k: f64,
        layout: &Layout,
    ) {
        use rayon::prelude::*;
        let np = layout.np;
        let parts: Vec<PosePart> = self
            .points
            .par_chunks_mut(POINTS_PER_TASK)
            .enumerate()
            .map(|(chunk, blocks)| {
                let mut part = PosePart::zeros(np);
                for (jj, pb) in blocks.iter_mut().enumerate() {
                    let j = chunk * POINTS_PER_TASK + jj;
                    pb.v.fill(0.0);
                    pb.g.fill(0.0);
                    pb.w.clear();
                    for &i in &by_point[j] {
                        accumulate(pb, &mut part, &obs[i], mounts, motions, &points[j], k, layout);
                    }
                }
                part
            })
            .collect();
        self.hpp.fill(0.0);
        self.gp.fill(0.0);
        for part in &parts {
            self.hpp += &part.h;
            self.gp += &part.g;
        }
    }

    /// The pose step at damping `lambda`: the points eliminated by their damped 3 × 3
    /// blocks (Schur complement) and the reduced system solved by Cholesky; with the damped
    /// blocks' inverses for the back-substitution. `None` when the reduced system is not
    /// positive definite.
    fn solve(&self, lambda: f64) -> Option<(DVector<f64>, Vec<Matrix3<f64>>)> {
        use rayon::prelude::*;
        let np = self.gp.len();
        let reduced: Vec<(PosePart, Vec<Matrix3<f64>>)> = self
            .points
            .par_chunks(POINTS_PER_TASK)
            .map(|blocks| {
                let mut part = PosePart::zeros(np);
                let mut invs = Vec::with_capacity(blocks.len());
                for pb in blocks {
                    let mut v = pb.v;
                    for d in 0..3 {
                        v[(d, d)] += lambda * v[(d, d)] + 1e-12;
                    }
                    let inv = v.try_inverse().unwrap_or_else(Matrix3::zeros);
                    // S -= W V⁻¹ Wᵀ and b += W V⁻¹ g_l, block by block (V⁻¹ is symmetric).
                    for &(ca, ref wa) in &pb.w {
                        let a = inv * wa;
                        let mut g = part.g.rows_mut(ca, 6);
                        g += a.transpose() * pb.g;
                        for &(cb, ref wb) in &pb.w {
                            let mut h = part.h.view_mut((ca, cb), (6, 6));
                            h -= a.transpose() * wb;
                        }
                    }
                    invs.push(inv);
                }
                (part, invs)
            })
            .collect();
        let mut s = self.hpp.clone();
        for d in 0..np {
            s[(d, d)] += lambda * (self.hpp[(d, d)] + 1e-9);
        }
        let mut b = -self.gp.clone();
        let mut v_inv = Vec::with_capacity(self.points.len());
        for (part, invs) in reduced {
            s += &part.h;
            b += &part.g;
            v_inv.extend(invs);
        }
        let dp = if np > 0 { s.cholesky()?.solve(&b) } else { DVector::zeros(0) };
        Some((dp, v_inv))
    }

    /// The mounts, motions and points moved by the pose step `dp` (the points
    /// back-substituted through `v_inv`).
    fn stepped(
        &self,
        mounts: &[CamFromWorld],
        motions: &[CamFromWorld],
        points: &[Vector3<f64>],
        dp: &DVector<f64>,
        v_inv: &[Matrix3<f64>],
        layout: &Layout,
    ) -> (Vec<CamFromWorld>, Vec<CamFromWorld>, Vec<Vector3<f64>>) {
        let new_mounts: Vec<CamFromWorld> = mounts
            .iter()
            .enumerate()
            .map(|(c, m)| layout.mount_col(c).map_or(*m, |col| apply_step(m, &dp.as_slice()[col..col + 6])))
            .collect();
        let new_motions: Vec<CamFromWorld> = motions
            .iter()
            .enumerate()
            .map(|(t, m)| layout.motion_col(t).map_or(*m, |col| apply_step(m, &dp.as_slice()[col..col + 6])))
            .collect();
        let new_points: Vec<Vector3<f64>> = points
            .iter()
            .zip(&self.points)
            .zip(v_inv)
            .map(|((p, pb), inv)| {
                let mut wtd = Vector3::zeros();
                for &(c, ref w) in &pb.w {
                    wtd += w * dp.fixed_rows::<6>(c);
                }
                p - inv * (pb.g + wtd)
            })
            .collect();
        (new_mounts, new_motions, new_points)
    }
}

/// Adds observation `o` of `point` to its point's block and to the pose part.
#[allow(clippy::too_many_arguments)]
fn accumulate(
    pb: &mut PointBlock,
    part: &mut PosePart,
    o: &RigObservation,
    mounts: &[CamFromWorld],
    motions: &[CamFromWorld],
    point: &Vector3<f64>,
    k: f64,
    layout: &Layout,
) {
    let (mount, motion) = (&mounts[o.camera], &motions[o.timestep]);
    let q = motion.r * point + motion.t;
    let y = mount.r * q + mount.t;
    if y.z <= 1e-9 {
        return;
    }
    let r = Vector2::new(y.x / y.z, y.y / y.z) - o.x;
    let n = r.norm();
    let w = if n <= k { 1.0 } else { k / n };
    let jp = Matrix2x3::new(1.0 / y.z, 0.0, -y.x / (y.z * y.z), 0.0, 1.0 / y.z, -y.y / (y.z * y.z));
    // d y / d point, d y / d mount increment, d y / d motion increment.
    let jl = jp * (mount.r * motion.r);
    let mut blocks: [(Option<usize>, SMatrix<f64, 2, 6>); 2] = [(None, SMatrix::zeros()), (None, SMatrix::zeros())];
    if let Some(col) = layout.mount_col(o.camera) {
        let mut d = SMatrix::<f64, 3, 6>::zeros();
        d.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
        d.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-y.cross_matrix()));
        blocks[0] = (Some(col), jp * d);
    }
    if let Some(col) = layout.motion_col(o.timestep) {
        let mut d = SMatrix::<f64, 3, 6>::zeros();
        d.fixed_view_mut::<3, 3>(0, 0).copy_from(&mount.r);
        d.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-mount.r * q.cross_matrix()));
        blocks[1] = (Some(col), jp * d);
    }
    pb.v += w * jl.transpose() * jl;
    pb.g += w * jl.transpose() * r;
    for (ca, ja) in blocks.iter().filter_map(|(c, m)| c.map(|c| (c, m))) {
        let mut g = part.g.rows_mut(ca, 6);
        g += w * ja.transpose() * r;
        *pb.w_mut(ca) += w * jl.transpose() * ja;
        for (cb, jb) in blocks.iter().filter_map(|(c, m)| c.map(|c| (c, m))) {
            let mut h = part.h.view_mut((ca, cb), (6, 6));
            h += w * ja.transpose() * jb;
        }
    }
}

fn baseline(mounts: &[CamFromWorld]) -> f64 {
    match (mounts.first(), mounts.last()) {
        (Some(a), Some(b)) => (a.centre() - b.centre()).norm(),
        _ => 0.0,
    }
}

/// Rescales the reconstruction about the first mount's centre at the first timestep (which
/// leaves that view and every projection as they are) so that the mounts' baseline stays
/// `gauge_m`: the scale is not observable, and left free, Levenberg–Marquardt lets it
/// drift by orders of magnitude. With the world scaled by s about c₀ (rig frames too, so
/// that the first motion stays the identity): t_c ← s t_c + (s − 1) R_c c₀ for a mount,
/// t_k ← s t_k + (1 − s)(c₀ − R_k c₀) for a motion, p ← c₀ + s (p − c₀) for a point.
fn hold_scale(mounts: &mut [CamFromWorld], motions: &mut [CamFromWorld], points: &mut [Vector3<f64>], gauge_m: f64) {
    let now = baseline(mounts);
    if !(gauge_m > 0.0 && now > 0.0 && now.is_finite()) {
        return;
    }
    let s = gauge_m / now;
    let c0 = mounts[0].centre();
    for m in mounts.iter_mut() {
        m.t = m.t * s + m.r * c0 * (s - 1.0);
    }
    for m in motions.iter_mut() {
        m.t = m.t * s + (c0 - m.r * c0) * (1.0 - s);
    }
    for p in points.iter_mut() {
        *p = c0 + (*p - c0) * s;
    }
}

fn finite(mounts: &[CamFromWorld], motions: &[CamFromWorld], points: &[Vector3<f64>]) -> Result<(), String> {
    let pose_ok = |p: &CamFromWorld| p.r.iter().chain(p.t.iter()).all(|v| v.is_finite());
    if mounts.iter().all(pose_ok) && motions.iter().all(pose_ok) && points.iter().all(|p| p.iter().all(|v| v.is_finite())) {
        Ok(())
    } else {
        Err("non-finite poses or points".into())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn pose(yaw: f64, pitch: f64, t: Vector3<f64>) -> CamFromWorld {
        let r = nalgebra::Rotation3::from_euler_angles(std::f64::consts::PI + pitch, 0.0, yaw).into_inner();
        CamFromWorld { r, t }
    }

    /// Three downward cameras on a bar, four timesteps along x, ground points: from
    /// perturbed mounts, motions and points, exact observations give back the truth (up to
    /// the free scale, fixed here by the baseline).
    #[test]
    fn exact_observations_recover_the_rig_and_its_motion() {
        let mounts_true: Vec<CamFromWorld> = (0..3)
            .map(|c| {
                let centre = Vector3::new(0.0, -0.45 + 0.45 * c as f64, 0.6);
                let p = pose(0.02 * c as f64, 0.1 - 0.1 * c as f64, Vector3::zeros());
                CamFromWorld { r: p.r, t: -(p.r * centre) }
            })
            .collect();
        let motions_true: Vec<CamFromWorld> = (0..4)
            .map(|k| {
                let r = nalgebra::Rotation3::from_euler_angles(0.01 * k as f64, -0.008 * k as f64, 0.003 * k as f64).into_inner();
                CamFromWorld { r, t: Vector3::new(-0.033 * k as f64, 0.002 * k as f64, 0.004 * (k % 2) as f64) }
            })
            .collect();
        let mut points_true = Vec::new();
        for i in 0..30 {
            for j in 0..20 {
                let z = if (i * 7 + j * 3) % 11 == 0 { 0.1 } else { 0.0 };
                points_true.push(Vector3::new(-0.3 + 0.025 * i as f64, -0.7 + 0.07 * j as f64, z));
            }
        }
        let mut obs = Vec::new();
        for (p, pt) in points_true.iter().enumerate() {
            for (k, m) in motions_true.iter().enumerate() {
                for (c, t) in mounts_true.iter().enumerate() {
                    let y = view_pose(t, m).apply(pt);
                    let x = Vector2::new(y.x / y.z, y.y / y.z);
                    if x.x.abs() < 0.6 && x.y.abs() < 0.45 {
                        obs.push(RigObservation { camera: c, timestep: k, point: p, x });
                    }
                }
            }
        }
        let mut mounts = mounts_true.clone();
        let mut motions = motions_true.clone();
        for (i, m) in mounts.iter_mut().enumerate().skip(1) {
            *m = apply_step(m, &[0.004, -0.003, 0.002 * i as f64, 0.01, -0.008, 0.006]);
        }
        for m in motions.iter_mut().skip(1) {
            *m = apply_step(m, &[0.01, 0.004, -0.003, 0.004, 0.005, -0.01]);
        }
        let mut points: Vec<Vector3<f64>> =
            points_true.iter().enumerate().map(|(i, p)| p + Vector3::new(0.002, -0.001, 0.003 * ((i % 3) as f64 - 1.0))).collect();
        let params = RigBaParams { huber: 1e-3, max_iterations: 50, cost_tolerance: 1e-14 };
        adjust(&mut mounts, &mut motions, &mut points, &obs, &params).unwrap();
        let residual_cost = cost(&mounts, &motions, &points, &obs, params.huber);
        assert!(residual_cost < 1e-16, "{residual_cost}");
        // Scale gauge: cam0 and timestep 0 are fixed, so the reconstruction is the truth
        // scaled about cam0's centre; compare relative poses after fixing the baseline.
        let centre = |p: &CamFromWorld| -(p.r.transpose() * p.t);
        let s = (centre(&mounts_true[2]) - centre(&mounts_true[0])).norm() / (centre(&mounts[2]) - centre(&mounts[0])).norm();
        for c in 1..3 {
            let rel = mounts[c].r * mounts_true[c].r.transpose();
            assert!(super::super::geometry::rotation_angle_rad(&rel) < 1e-7, "mount {c}");
            let c0 = centre(&mounts[0]);
            let scaled = c0 + (centre(&mounts[c]) - c0) * s;
            assert!((scaled - centre(&mounts_true[c])).norm() < 1e-8, "mount {c}: {scaled} vs {}", centre(&mounts_true[c]));
        }
        for k in 1..4 {
            let rel = motions[k].r * motions_true[k].r.transpose();
            assert!(super::super::geometry::rotation_angle_rad(&rel) < 1e-7, "motion {k}");
        }
    }

    /// The reduced step (points eliminated block by block, sparse point–pose blocks,
    /// chunked in parallel) is the step of the full damped normal equations JᵀWJ δ = −JᵀWr,
    /// with J from central differences of the projections under the same increments and the
    /// system solved densely: over two chunks of points, with some residuals past the
    /// Huber knee and some views blind to some points.
    #[test]
    fn reduced_step_matches_the_full_dense_solve() {
        let (nc, nk) = (3usize, 3usize);
        let mounts: Vec<CamFromWorld> = (0..nc)
            .map(|c| {
                let centre = Vector3::new(0.01 * c as f64, -0.45 + 0.45 * c as f64, 0.6);
                let p = pose(0.02 * c as f64, 0.1 - 0.1 * c as f64, Vector3::zeros());
                apply_step(&CamFromWorld { r: p.r, t: -(p.r * centre) }, &[0.003, -0.002, 0.001 * c as f64, 0.004, -0.003, 0.002])
            })
            .collect();
        let motions: Vec<CamFromWorld> = (0..nk)
            .map(|k| {
                let r = nalgebra::Rotation3::from_euler_angles(0.01 * k as f64, -0.008 * k as f64, 0.003 * k as f64).into_inner();
                CamFromWorld { r, t: Vector3::new(-0.033 * k as f64, 0.002 * k as f64, 0.004 * (k % 2) as f64) }
            })
            .collect();
        let points: Vec<Vector3<f64>> = (0..300)
            .map(|i| Vector3::new(-0.3 + 0.004 * i as f64, -0.6 + 0.0041 * ((i * 37) % 300) as f64, 0.01 * ((i % 5) as f64 - 2.0)))
            .collect();
        let mut obs = Vec::new();
        for (p, pt) in points.iter().enumerate() {
            for (k, m) in motions.iter().enumerate() {
                for (c, t) in mounts.iter().enumerate() {
                    if (p + 2 * k + c) % 4 == 0 {
                        continue; // this view does not see the point
                    }
                    let y = view_pose(t, m).apply(pt);
                    let noise = Vector2::new(0.002 * ((p * 7 + c) % 5) as f64 - 0.004, 0.0015 * ((p * 3 + k) % 7) as f64 - 0.0045);
                    obs.push(RigObservation { camera: c, timestep: k, point: p, x: Vector2::new(y.x / y.z, y.y / y.z) + noise });
                }
            }
        }
        let layout = Layout { nc, np: 6 * (nc - 1 + nk - 1) };
        let np = layout.np;
        let mut by_point: Vec<Vec<usize>> = vec![Vec::new(); points.len()];
        for (i, o) in obs.iter().enumerate() {
            by_point[o.point].push(i);
        }
        let k = 3e-3;
        let lambda = 1e-3;
        let mut eq = NormalEquations::new(np, points.len());
        eq.build(&mounts, &motions, &points, &obs, &by_point, k, &layout);
        let (dp, v_inv) = eq.solve(lambda).unwrap();
        let (_, _, new_points) = eq.stepped(&mounts, &motions, &points, &dp, &v_inv, &layout);

        // The full system, parameters [free poses | points], from central differences.
        let n = np + 3 * points.len();
        let residual = |mounts: &[CamFromWorld], motions: &[CamFromWorld], points: &[Vector3<f64>], o: &RigObservation| {
            let y = view_pose(&mounts[o.camera], &motions[o.timestep]).apply(&points[o.point]);
            Vector2::new(y.x / y.z, y.y / y.z) - o.x
        };
        let h = 1e-6;
        let mut jtj = DMatrix::<f64>::zeros(n, n);
        let mut jtr = DVector::<f64>::zeros(n);
        let mut huber_weighted = 0;
        for o in &obs {
            let r = residual(&mounts, &motions, &points, o);
            let w = if r.norm() <= k { 1.0 } else { k / r.norm() };
            huber_weighted += usize::from(w < 1.0);
            let mut jac = DMatrix::<f64>::zeros(2, n);
            let mut column = |col: usize,
                              plus: (Vec<CamFromWorld>, Vec<CamFromWorld>, Vec<Vector3<f64>>),
                              minus: (Vec<CamFromWorld>, Vec<CamFromWorld>, Vec<Vector3<f64>>)| {
                let d = (residual(&plus.0, &plus.1, &plus.2, o) - residual(&minus.0, &minus.1, &minus.2, o)) / (2.0 * h);
                jac[(0, col)] = d.x;
                jac[(1, col)] = d.y;
            };
            // Pose `i` of `poses` moved by ±h along increment component d.
            let moved = |poses: &[CamFromWorld], i: usize, d: usize| {
                let shifted = |sign: f64| {
                    let mut step = [0.0; 6];
                    step[d] = sign * h;
                    let mut out = poses.to_vec();
                    out[i] = apply_step(&poses[i], &step);
                    out
                };
                (shifted(1.0), shifted(-1.0))
            };
            for d in 0..6 {
                if let Some(col) = layout.mount_col(o.camera) {
                    let (plus, minus) = moved(&mounts, o.camera, d);
                    column(col + d, (plus, motions.clone(), points.clone()), (minus, motions.clone(), points.clone()));
                }
                if let Some(col) = layout.motion_col(o.timestep) {
                    let (plus, minus) = moved(&motions, o.timestep, d);
                    column(col + d, (mounts.clone(), plus, points.clone()), (mounts.clone(), minus, points.clone()));
                }
            }
            for d in 0..3 {
                let (mut plus, mut minus) = (points.clone(), points.clone());
                plus[o.point][d] += h;
                minus[o.point][d] -= h;
                column(np + 3 * o.point + d, (mounts.clone(), motions.clone(), plus), (mounts.clone(), motions.clone(), minus));
            }
            jtj += w * jac.transpose() * &jac;
            jtr += w * jac.transpose() * r;
        }
        assert!(huber_weighted > 50 && huber_weighted < obs.len() - 50, "{huber_weighted} of {} past the knee", obs.len());
        // The same damping: the pose diagonal by lambda (H_dd + 1e-9), the points' by
        // lambda V_dd + 1e-12.
        let mut damped = jtj.clone();
        for d in 0..n {
            damped[(d, d)] += if d < np { lambda * (jtj[(d, d)] + 1e-9) } else { lambda * jtj[(d, d)] + 1e-12 };
        }
        let full = damped.cholesky().unwrap().solve(&(-jtr));
        let scale = full.amax();
        assert!(scale > 1e-4, "a step worth comparing: {scale}");
        for d in 0..np {
            assert!((dp[d] - full[d]).abs() < 1e-5 * scale, "pose parameter {d}: {} vs {}", dp[d], full[d]);
        }
        for (j, (p, q)) in points.iter().zip(&new_points).enumerate() {
            let want = Vector3::new(full[np + 3 * j], full[np + 3 * j + 1], full[np + 3 * j + 2]);
            assert!(((q - p) - want).amax() < 1e-5 * scale, "point {j}: {} vs {want}", q - p);
        }
    }
}
