//! Fast Explicit Diffusion (FED) step sizes.
//!
//! Grewenig, Weickert, Bruhn, "From box filtering to fast explicit diffusion" (DAGM 2010),
//! as used by AKAZE (Alcantarilla et al., BMVC 2013, §3, eq. 5–6): one FED cycle of n
//! explicit steps with varying sizes
//!
//! tau_i = tau_max / (2 cos²(π (2i + 1) / (4n + 2))),  i = 0 … n-1        (BMVC eq. 6)
//!
//! reaches the stopping time theta_n = tau_max (n² + n) / 3 in n steps, where steps of the
//! constant size tau_max would need (n + 1) / 3 times as many. Only the whole cycle is
//! stable (single steps exceed tau_max); the
//! order matters for rounding errors, so they are permuted with the kappa-cycle of the
//! reference FED library (kappa = n/2 modulo the smallest prime > n).

/// The stability limit of the explicit 4-neighbour scheme with conductivity <= 1 used by
/// AKAZE's diffusion step (0.25 = 1/(2 · dimensions)).
pub const TAU_MAX: f32 = 0.25;

/// The n step sizes of one FED cycle with stability limit `tau_max` (BMVC eq. 6), in the
/// closed-form order i = 0 … n-1; each multiplied by `scale` (1 for a full cycle).
#[must_use]
pub fn fed_step_sizes(n: usize, tau_max: f32, scale: f32) -> Vec<f32> {
    let c = 1.0 / (4.0 * n as f64 + 2.0);
    let d = f64::from(scale) * f64::from(tau_max) / 2.0;
    (0..n)
        .map(|i| {
            let h = (std::f64::consts::PI * (2.0 * i as f64 + 1.0) * c).cos();
            (d / (h * h)) as f32
        })
        .collect()
}

/// Steps of the fewest-step FED cycle reaching the diffusion time `time` (pixel² / 2 units,
/// t = sigma² / 2) with stability limit `tau_max`, reordered for numerical stability.
/// Their sum is `time`. Empty for a non-positive or non-finite time.
#[must_use]
pub fn fed_cycle_for_time(time: f32, tau_max: f32) -> Vec<f32> {
    if !(time.is_finite() && time > 0.0 && tau_max > 0.0) {
        return Vec::new();
    }
    // theta_n = tau_max (n² + n) / 3 >= time  <=>  n >= sqrt(3 time / tau_max + 1/4) - 1/2.
    let t = f64::from(time);
    let tm = f64::from(tau_max);
    let n = ((3.0 * t / tm + 0.25).sqrt() - 0.5 - 1.0e-8).ceil().max(1.0) as usize;
    // Shrink the cycle so that it ends exactly at `time`.
    let scale = (3.0 * t / (tm * (n * (n + 1)) as f64)) as f32;
    reorder_kappa(&fed_step_sizes(n, tau_max, scale))
}

fn is_prime(p: usize) -> bool {
    if p < 2 {
        return false;
    }
    let mut d = 2;
    while d * d <= p {
        if p.is_multiple_of(d) {
            return false;
        }
        d += 1;
    }
    true
}

/// Permutes the steps with the kappa-cycle: index ((k+1) kappa mod prime) - 1, skipping
/// indices >= n, kappa = n / 2, prime the smallest prime > n.
fn reorder_kappa(tau: &[f32]) -> Vec<f32> {
    let n = tau.len();
    if n < 3 {
        return tau.to_vec();
    }
    let kappa = n / 2;
    let mut prime = n + 1;
    while !is_prime(prime) {
        prime += 1;
    }
    let mut out = Vec::with_capacity(n);
    let mut k = 0usize;
    while out.len() < n {
        let idx = ((k + 1) * kappa) % prime;
        k += 1;
        if idx >= 1 && idx <= n {
            out.push(tau[idx - 1]);
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn kappa_reordering_is_a_permutation() {
        for n in 1..40 {
            let tau: Vec<f32> = (0..n).map(|i| i as f32).collect();
            let mut r = reorder_kappa(&tau);
            r.sort_by(f32::total_cmp);
            assert_eq!(r, tau, "n = {n}");
        }
    }
}
