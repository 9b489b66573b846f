//! The closed forms of the hypothesis stage: heights from toe lengths (and back), the
//! Steiner circumellipse, line intersection, the total-least-squares line and the tip
//! triangulated from the toes' rays.

use crate::ground::GroundGrid;
use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};

/// Height of a spear from one toe (docs/design.md §5.2): h = l z / (d + l), with d the
/// horizontal distance of the base from the camera's foot point and z the camera height.
/// Returns 0 for degenerate input (non-positive d + l).
#[must_use]
pub fn height_from_toe(toe_length_m: f64, base_distance_m: f64, camera_height_m: f64) -> f64 {
    let den = base_distance_m + toe_length_m;
    if den <= 0.0 || !den.is_finite() { 0.0 } else { toe_length_m * camera_height_m / den }
}

/// Toe length of a point at height h above a base at distance d from a camera at height
/// z: l = d h / (z - h) (the forward model of [`height_from_toe`]); `None` when h >= z.
#[must_use]
pub fn toe_from_height(height_m: f64, base_distance_m: f64, camera_height_m: f64) -> Option<f64> {
    (height_m < camera_height_m).then(|| base_distance_m * height_m / (camera_height_m - height_m))
}

/// The Steiner circumellipse of a triangle as the matrix 2C (m^2): the ellipse is
/// {x : (x - mu)^T (2C)^-1 (x - mu) = 1}, its semi-axes are the square roots of the
/// eigenvalues of 2C.
#[must_use]
pub fn steiner_matrix(v: &[Vector2<f64>; 3]) -> Matrix2<f64> {
    let mu = (v[0] + v[1] + v[2]) / 3.0;
    let c = v.iter().fold(Matrix2::zeros(), |acc, p| {
        let d = p - mu;
        acc + d * d.transpose()
    }) / 3.0;
    c * 2.0
}

/// Intersection of two lines given by a point and a direction; `None` when (nearly) parallel.
#[must_use]
pub fn intersect_lines(p1: &Vector2<f64>, d1: &Vector2<f64>, p2: &Vector2<f64>, d2: &Vector2<f64>) -> Option<Vector2<f64>> {
    let den = d1.x * d2.y - d1.y * d2.x;
    // sin of the angle between unit directions; below ~0.6 degrees they are parallel.
    if den.abs() < 1e-2 {
        return None;
    }
    let w = p2 - p1;
    let s = (w.x * d2.y - w.y * d2.x) / den;
    Some(p1 + d1 * s)
}

/// Total-least-squares line (point, unit direction) through points; `None` when fewer
/// than two or degenerate.
#[must_use]
pub fn tls_line(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, Vector2<f64>)> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let m = points.iter().fold(Matrix2::zeros(), |acc, p| {
        let d = p - c;
        acc + d * d.transpose()
    }) / n;
    let eig = SymmetricEigen::new(m);
    let i = if eig.eigenvalues[0] >= eig.eigenvalues[1] { 0 } else { 1 };
    let d = Vector2::new(eig.eigenvectors[(0, i)], eig.eigenvectors[(1, i)]).try_normalize(1e-12)?;
    (eig.eigenvalues[i] > 0.0).then_some((c, d))
}

/// The point closest (least squares) to rays from each camera centre through its toe's
/// far end on the ground: the spear tip, wherever it leans. A vertical spear's toes give
/// back h_i = l_i z_i / (d_i + l_i); a leaning one's do not (its tip is off the base's
/// vertical), which biases the per-camera formula by up to ~2 cm at 7 degrees.
/// Returns (tip, largest distance of the tip from a ray), `None` when the rays are
/// (nearly) parallel or fewer than two.
#[must_use]
pub fn triangulate_tip(rays: &[(Vector3<f64>, Vector3<f64>)]) -> Option<(Vector3<f64>, f64)> {
    if rays.len() < 2 {
        return None;
    }
    let mut a = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    let mut projectors = Vec::with_capacity(rays.len());
    for (origin, through) in rays {
        let u = (through - origin).try_normalize(1e-12)?;
        let p = Matrix3::identity() - u * u.transpose();
        a += p;
        rhs += p * origin;
        projectors.push((p, *origin));
    }
    // Parallel rays make A singular in one direction: refuse ill-conditioned systems.
    let eig = a.symmetric_eigenvalues();
    if eig.min() < 1e-3 * eig.max() {
        return None;
    }
    let tip = a.try_inverse()? * rhs;
    let residual = projectors.iter().map(|(p, o)| (p * (tip - o)).norm()).fold(0.0, f64::max);
    (tip.iter().all(|v| v.is_finite()) && residual.is_finite()).then_some((tip, residual))
}

/// The longest side of a triangle (m).
pub(super) fn longest_side(v: &[Vector2<f64>; 3]) -> f64 {
    (v[0] - v[1]).norm().max((v[0] - v[2]).norm()).max((v[1] - v[2]).norm())
}

/// Whether `p` lies within `margin` of the grid region.
pub(super) fn near_grid(grid: &GroundGrid, p: &Vector2<f64>, margin: f64) -> bool {
    p.x >= grid.x_min_m() - margin && p.x <= grid.x_max_m + margin && p.y >= grid.y_min_m() - margin && p.y <= grid.y_max_m + margin
}
