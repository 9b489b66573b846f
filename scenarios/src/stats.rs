//! Binomial confidence intervals and the pooling of run figures over seeds
//! (docs/design.md §6.3).
//!
//! A run's rates rest on a few spears (a 5 m bed holds about 11 harvestable ones, so
//! one spear moves its success rate by 9 points); every rate the twin prints therefore
//! comes with its 95 % Wilson score interval, and figures over several seeds are pooled
//! from the counts (never as means of per-run rates). The Wilson interval is used
//! rather than the normal approximation because it stays inside [0, 1] and keeps close
//! to its nominal coverage for the small counts and the rates near 0 and 1 that a run
//! produces (Newcombe 1998, method 3).

use serde::Serialize;

/// The standard normal quantile of a two-sided 95 % interval, z(0.975).
pub const Z_95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval `[lo, hi]` of `successes` out of `trials` at normal quantile
/// `z` (Newcombe 1998, method 3, without continuity correction). With no trials the
/// rate is unknown and the interval is `[0, 1]`. `successes` above `trials` is clamped
/// to `trials`.
#[must_use]
pub fn wilson(successes: usize, trials: usize, z: f64) -> [f64; 2] {
    if trials == 0 {
        return [0.0, 1.0];
    }
    let n = trials as f64;
    let p = successes.min(trials) as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    // At p = 0 and p = 1 the bound is exactly 0 and 1; rounding must not move it.
    let lo = if successes == 0 { 0.0 } else { (centre - half).max(0.0) };
    let hi = if successes >= trials { 1.0 } else { (centre + half).min(1.0) };
    [lo, hi]
}

/// The 95 % Wilson interval of `successes` out of `trials`.
#[must_use]
pub fn wilson95(successes: usize, trials: usize) -> [f64; 2] {
    wilson(successes, trials, Z_95)
}

/// A rate with the counts it comes from and its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    /// Successes.
    pub k: usize,
    /// Trials.
    pub n: usize,
    /// k / n (`empty` when n = 0).
    pub rate: f64,
    /// 95 % Wilson score interval.
    pub ci95: [f64; 2],
}

impl Rate {
    /// `k` of `n`, with `empty` as the rate when `n` is 0.
    #[must_use]
    pub fn new(k: usize, n: usize, empty: f64) -> Self {
        Self { k, n, rate: if n == 0 { empty } else { k as f64 / n as f64 }, ci95: wilson95(k, n) }
    }

    /// "90.9 % (10/11, 95 % CI 62–98 %)".
    #[must_use]
    pub fn text(&self) -> String {
        format!("{:.1} % ({}/{}, 95 % CI {:.0}–{:.0} %)", 100.0 * self.rate, self.k, self.n, 100.0 * self.ci95[0], 100.0 * self.ci95[1])
    }
}

/// Root mean square pooled over groups given as (RMS, count): the RMS over all their
/// values. Groups without values (count 0 or no RMS) are skipped; `None` when no value
/// is left.
#[must_use]
pub fn pooled_rmse(groups: impl IntoIterator<Item = (Option<f64>, usize)>) -> Option<f64> {
    let (mut se, mut n) = (0.0, 0usize);
    for (rms, count) in groups {
        if let Some(r) = rms.filter(|r| r.is_finite())
            && count > 0
        {
            se += r * r * count as f64;
            n += count;
        }
    }
    (n > 0).then(|| (se / n as f64).sqrt())
}

/// Whether two intervals overlap (touching counts as overlapping).
#[must_use]
pub fn overlaps(a: [f64; 2], b: [f64; 2]) -> bool {
    a[0] <= b[1] && b[0] <= a[1]
}

/// The Wilson interval of a rate `p` observed over `n` trials (real-valued: the
/// interval a rate would have at a hypothetical number of trials).
fn wilson_at_rate(p: f64, n: f64) -> [f64; 2] {
    let z2 = Z_95 * Z_95;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = Z_95 / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [centre - half, centre + half]
}

/// Largest number of trials [`trials_to_resolve`] searches.
const MAX_TRIALS: usize = 100_000_000;

/// The smallest number of trials per setting at which the 95 % Wilson intervals of two
/// rates `p1` and `p2` (each observed over that many trials) no longer overlap: how many
/// spears it would take to tell the two settings apart at the observed rates. `None`
/// when the rates are equal, not finite, or would need more than 10⁸ trials.
#[must_use]
pub fn trials_to_resolve(p1: f64, p2: f64) -> Option<usize> {
    if !(p1.is_finite() && p2.is_finite()) || p1 == p2 {
        return None;
    }
    let (p1, p2) = (p1.clamp(0.0, 1.0), p2.clamp(0.0, 1.0));
    let resolved = |n: usize| !overlaps(wilson_at_rate(p1, n as f64), wilson_at_rate(p2, n as f64));
    // The gap between the intervals grows with n: double until resolved, then bisect.
    let mut hi = 1;
    while !resolved(hi) {
        hi *= 2;
        if hi > MAX_TRIALS {
            return None;
        }
    }
    let mut lo = hi / 2;
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if resolved(mid) { hi = mid } else { lo = mid }
    }
    Some(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 5e-5 && (a[1] - b[1]).abs() < 5e-5
    }

    /// Newcombe (1998), "Two-sided confidence intervals for the single proportion:
    /// comparison of seven methods", Stat. Med. 17:857-872, Table II, method 3 (Wilson
    /// score without continuity correction), to the four decimals printed there.
    #[test]
    fn wilson_matches_newcombe_1998_table_ii() {
        assert!(close(wilson95(81, 263), [0.2553, 0.3662]), "{:?}", wilson95(81, 263));
        assert!(close(wilson95(15, 148), [0.0624, 0.1605]), "{:?}", wilson95(15, 148));
        assert!(close(wilson95(0, 20), [0.0, 0.1611]), "{:?}", wilson95(0, 20));
        assert!(close(wilson95(1, 29), [0.0061, 0.1718]), "{:?}", wilson95(1, 29));
    }

    #[test]
    fn wilson_edge_cases() {
        assert_eq!(wilson95(0, 0), [0.0, 1.0]);
        let all = wilson95(11, 11);
        assert_eq!(all[1], 1.0);
        // n/n: lower bound n / (n + z²) in closed form.
        assert!((all[0] - 11.0 / (11.0 + Z_95 * Z_95)).abs() < 1e-12, "{all:?}");
        let none = wilson95(0, 11);
        assert_eq!(none[0], 0.0);
        assert!((none[1] - Z_95 * Z_95 / (11.0 + Z_95 * Z_95)).abs() < 1e-12, "{none:?}");
        // Symmetry: k of n mirrors n - k of n.
        let (a, b) = (wilson95(3, 17), wilson95(14, 17));
        assert!((a[0] - (1.0 - b[1])).abs() < 1e-12 && (a[1] - (1.0 - b[0])).abs() < 1e-12);
        // The interval holds the rate and narrows with more trials.
        let (w1, w2) = (wilson95(8, 10), wilson95(80, 100));
        assert!(w1[0] < 0.8 && 0.8 < w1[1] && w2[1] - w2[0] < w1[1] - w1[0]);
        assert_eq!(wilson95(12, 11), wilson95(11, 11));
    }

    #[test]
    fn rate_text_reads_as_in_the_report() {
        assert_eq!(Rate::new(10, 11, 1.0).text(), "90.9 % (10/11, 95 % CI 62–98 %)");
        assert_eq!(Rate::new(0, 0, 1.0).rate, 1.0);
    }

    #[test]
    fn pooled_rmse_is_the_rms_of_all_values() {
        // Values {3, 4} (RMS √12.5) and {0, 0, 6} (RMS √12): all five give √(61/5).
        let p = pooled_rmse([(Some(12.5_f64.sqrt()), 2), (Some(12.0_f64.sqrt()), 3), (None, 0), (Some(5.0), 0)]);
        assert!((p.unwrap_or(f64::NAN) - (61.0_f64 / 5.0).sqrt()).abs() < 1e-12);
        assert_eq!(pooled_rmse([(None, 3)]), None);
    }

    #[test]
    fn trials_to_resolve_separates_the_intervals() {
        // 90 % against 80 %: the intervals separate at n trials each and overlap at n - 1,
        // checked with the integer-count interval at counts that are exact rates.
        let n = trials_to_resolve(0.9, 0.8).unwrap_or(0);
        assert!(n > 100 && n < 300, "{n}");
        let m = 10 * n.div_ceil(10);
        assert!(!overlaps(wilson95(9 * m / 10, m), wilson95(8 * m / 10, m)), "{m}");
        let m = 10 * ((n - 1) / 10);
        assert!(overlaps(wilson95(9 * m / 10, m), wilson95(8 * m / 10, m)), "{m}");
        // The normal approximation z (sqrt(p1 q1) + sqrt(p2 q2)) / |p1 - p2|, squared, is
        // within a few per cent of it.
        let approx = (Z_95 * (0.09_f64.sqrt() + 0.16_f64.sqrt()) / 0.1).powi(2);
        assert!((n as f64 / approx - 1.0).abs() < 0.05, "{n} vs {approx}");
        assert_eq!(trials_to_resolve(0.5, 0.5), None);
        assert_eq!(trials_to_resolve(f64::NAN, 0.5), None);
    }
}
