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

    /// OpenCV's `fed_is_prime_internal` (modules/features2d/src/kaze/fed.cpp) reduced to
    /// its definition: trial division.
    fn reference_is_prime(p: i64) -> bool {
        p >= 2 && (2..p).take_while(|d| d * d <= p).all(|d| p % d != 0)
    }

    /// `fed_tau_internal` with reordering, transcribed from OpenCV's
    /// modules/features2d/src/kaze/fed.cpp (Alcantarilla and Nuevo's AKAZE code, after the
    /// FED library of Grewenig et al.): single-precision step sizes in closed-form order,
    /// then `tau[l] = tauh[index]` with `index = ((k+1) kappa) % prime - 1`, k advanced
    /// past every index >= n, kappa = n / 2, prime the smallest prime > n.
    fn reference_fed_tau_internal(n: usize, scale: f32, tau_max: f32) -> Vec<f32> {
        let c = 1.0f32 / (4.0 * n as f32 + 2.0);
        let d = scale * tau_max / 2.0;
        let tauh: Vec<f32> = (0..n)
            .map(|k| {
                let h = (std::f32::consts::PI * (2.0 * k as f32 + 1.0) * c).cos();
                d / (h * h)
            })
            .collect();
        let n = n as i64;
        let kappa = n / 2;
        let mut prime = n + 1;
        while !reference_is_prime(prime) {
            prime += 1;
        }
        let mut tau = Vec::new();
        let mut k = 0i64;
        while (tau.len() as i64) < n {
            let mut index = ((k + 1) * kappa) % prime - 1;
            while index >= n {
                k += 1;
                index = ((k + 1) * kappa) % prime - 1;
            }
            tau.push(tauh[index as usize]);
            k += 1;
        }
        tau
    }

    /// OpenCV's `fed_tau_by_cycle_time`: the fewest steps reaching `t`, then the cycle
    /// scaled to end at `t`.
    fn reference_fed_tau_by_cycle_time(t: f32, tau_max: f32) -> Vec<f32> {
        let n = ((3.0f32 * t / tau_max + 0.25).sqrt() - 0.5 - 1.0e-8).ceil() as usize;
        let scale = 3.0 * t / (tau_max * (n * (n + 1)) as f32);
        reference_fed_tau_internal(n, scale, tau_max)
    }

    /// The kappa-cycle order of the reference for n = 5, 8 and 13, worked out by hand from
    /// index = ((k+1) kappa mod prime) - 1: n = 5 (kappa 2, prime 7) takes the multiples
    /// 2, 4, (6), 1, 3, 5; n = 8 (kappa 4, prime 11) 4, 8, 1, 5, (9), 2, 6, (10), 3, 7;
    /// n = 13 (kappa 6, prime 17) 6, 12, 1, 7, 13, 2, 8, (14), 3, 9, (15), 4, 10, (16),
    /// 5, 11 (in brackets: skipped, > n).
    const KAPPA_ORDERS: [&[usize]; 3] = [&[1, 3, 0, 2, 4], &[3, 7, 0, 4, 1, 5, 2, 6], &[5, 11, 0, 6, 12, 1, 7, 2, 8, 3, 9, 4, 10]];

    #[test]
    fn kappa_reordering_matches_the_reference_cycle() {
        for order in KAPPA_ORDERS {
            let n = order.len();
            // Tagged steps: the reordering's output names the closed-form index it took.
            let tags: Vec<f32> = (0..n).map(|i| i as f32).collect();
            let got: Vec<usize> = reorder_kappa(&tags).iter().map(|t| *t as usize).collect();
            assert_eq!(got, order, "n = {n}");
            // The transcribed reference produces the same order.
            let unordered = fed_step_sizes(n, 1.0, 1.0);
            let reference = reference_fed_tau_internal(n, 1.0, 1.0);
            let by_order: Vec<f32> = order.iter().map(|&i| unordered[i]).collect();
            for (a, b) in by_order.iter().zip(&reference) {
                assert!((a - b).abs() <= 1e-5 * b, "n = {n}: {by_order:?} vs {reference:?}");
            }
        }
    }

    #[test]
    fn fed_cycles_match_the_reference_implementation() {
        for n in [5usize, 8, 13] {
            // A time inside (theta_{n-1}, theta_n], theta_n = tau_max (n² + n) / 3: the
            // cycle has n steps.
            let theta = |n: usize| TAU_MAX * (n * n + n) as f32 / 3.0;
            let time = 0.5 * (theta(n - 1) + theta(n));
            let got = fed_cycle_for_time(time, TAU_MAX);
            let want = reference_fed_tau_by_cycle_time(time, TAU_MAX);
            assert_eq!(got.len(), n);
            assert_eq!(want.len(), n);
            // Single-precision cosines in the reference, double in fed.rs: the steps
            // agree to a few f32 ulps (more for the longest steps, whose cosines are small).
            for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!((a - b).abs() <= 1e-5 * b, "n = {n}, step {i}: {got:?} vs {want:?}");
            }
            let sum: f32 = got.iter().sum();
            assert!((sum - time).abs() < 1e-5 * time, "n = {n}: {sum} vs {time}");
        }
    }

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
