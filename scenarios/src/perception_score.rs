//! Perception scores against ground truth (docs/design.md §6): recall and precision of harvest
//! targets over the harvestable spears (match radius 15 mm in the ground plane, each
//! spear and each target matched at most once, closest pairs first), localisation and
//! height RMSE of the matched pairs, false tracks, and the latency per timestep.

use serde::Serialize;

/// Match radius in the ground plane, m.
pub const MATCH_RADIUS_M: f64 = 0.015;

/// A target or track estimate to score: base position (world frame, m) and height (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Base position, world frame, m.
    pub xy_m: [f64; 2],
    /// Height, m.
    pub height_m: f64,
}

/// The `perception` block of report.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerceptionReport {
    /// Where the targets came from (`pipeline` or `oracle`).
    pub source: String,
    /// Matched harvestable spears / harvestable spears.
    pub recall: f64,
    /// 95 % Wilson score interval of the recall (`matched` of `harvestable`).
    pub recall_ci95: [f64; 2],
    /// Matched targets / targets (0 when there were harvestable spears and no target).
    pub precision: f64,
    /// 95 % Wilson interval of the precision (`matched` of `targets`).
    pub precision_ci95: [f64; 2],
    /// RMS ground-plane distance of matched targets to their spears' bases, mm (null
    /// without a match).
    pub localisation_rmse_mm: Option<f64>,
    /// RMS height error of matched targets, mm (null without a match).
    pub height_rmse_mm: Option<f64>,
    /// Valid tracks farther than the match radius from every spear's base.
    pub false_tracks: usize,
    /// false_tracks / valid tracks (0 without tracks).
    pub false_track_rate: f64,
    /// Median latency from a frame to its targets, ms.
    pub latency_ms_median: f64,
    /// 99th percentile (nearest rank) of the latency, ms.
    pub latency_ms_p99: f64,
    /// Targets issued.
    pub targets: usize,
    /// Targets matched to a harvestable spear.
    pub matched: usize,
    /// Harvestable spears on the bed.
    pub harvestable: usize,
    /// Tracks that became valid.
    pub valid_tracks: usize,
    /// Frames perceived (0 for the oracle).
    pub frames: u64,
    /// Frames whose pipeline step failed.
    pub frames_failed: usize,
    /// Where the pipeline lost each missed harvestable spear and what each false target
    /// was (`crate::perception_failures`); absent for the oracle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failures: Option<crate::perception_failures::PerceptionFailures>,
}

/// Nearest-rank percentile `q` in [0, 1] of `values` (0 when empty).
#[must_use]
pub fn percentile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let rank = (q.clamp(0.0, 1.0) * v.len() as f64).ceil().max(1.0) as usize;
    v[rank.min(v.len()) - 1]
}

/// Ground-plane distance between two points, m.
pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// One-to-one matching of estimates to spears within `radius_m`, closest pairs first.
/// Returns, per spear, the index of its estimate.
#[must_use]
pub fn match_estimates(spears: &[[f64; 2]], estimates: &[Estimate], radius_m: f64) -> Vec<Option<usize>> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, s) in spears.iter().enumerate() {
        for (j, e) in estimates.iter().enumerate() {
            let d = dist(*s, e.xy_m);
            if d < radius_m {
                pairs.push((d, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut of_spear = vec![None; spears.len()];
    let mut used = vec![false; estimates.len()];
    for (_, i, j) in pairs {
        if of_spear[i].is_none() && !used[j] {
            of_spear[i] = Some(j);
            used[j] = true;
        }
    }
    of_spear
}

/// Scores targets and tracks against a bed. Returns the report and, per spear of the
/// bed (in its order), the index of the target matched to it.
#[must_use]
pub fn score(
    source: &str,
    bed: &scenes::Bed,
    targets: &[Estimate],
    tracks: &[Estimate],
    latencies_ms: &[f64],
) -> (PerceptionReport, Vec<Option<usize>>) {
    let harvestable: Vec<usize> = (0..bed.spears.len()).filter(|&i| bed.spears[i].harvestable).collect();
    let bases: Vec<[f64; 2]> =
        harvestable.iter().map(|&i| [f64::from(bed.spears[i].base_m.x), f64::from(bed.spears[i].base_m.y)]).collect();
    let m = match_estimates(&bases, targets, MATCH_RADIUS_M);
    let mut of_spear = vec![None; bed.spears.len()];
    let (mut se_loc, mut se_h, mut n) = (0.0, 0.0, 0usize);
    for (k, j) in m.iter().enumerate() {
        let Some(j) = *j else { continue };
        let s = &bed.spears[harvestable[k]];
        of_spear[harvestable[k]] = Some(j);
        se_loc += dist(bases[k], targets[j].xy_m).powi(2);
        se_h += (targets[j].height_m - f64::from(s.height_m)).powi(2);
        n += 1;
    }
    let all_bases: Vec<[f64; 2]> = bed.spears.iter().map(|s| [f64::from(s.base_m.x), f64::from(s.base_m.y)]).collect();
    let false_tracks = tracks.iter().filter(|t| all_bases.iter().all(|b| dist(*b, t.xy_m) >= MATCH_RADIUS_M)).count();
    let rmse = |se: f64| (n > 0).then(|| 1e3 * (se / n as f64).sqrt());
    let report = PerceptionReport {
        source: source.to_owned(),
        recall: if harvestable.is_empty() { 1.0 } else { n as f64 / harvestable.len() as f64 },
        recall_ci95: crate::stats::wilson95(n, harvestable.len()),
        precision_ci95: crate::stats::wilson95(n, targets.len()),
        precision: if targets.is_empty() { if harvestable.is_empty() { 1.0 } else { 0.0 } } else { n as f64 / targets.len() as f64 },
        localisation_rmse_mm: rmse(se_loc),
        height_rmse_mm: rmse(se_h),
        false_tracks,
        false_track_rate: if tracks.is_empty() { 0.0 } else { false_tracks as f64 / tracks.len() as f64 },
        latency_ms_median: percentile(latencies_ms, 0.5),
        latency_ms_p99: percentile(latencies_ms, 0.99),
        targets: targets.len(),
        matched: n,
        harvestable: harvestable.len(),
        valid_tracks: tracks.len(),
        frames: 0,
        frames_failed: 0,
        failures: None,
    };
    (report, of_spear)
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;

    fn est(x: f64, y: f64) -> Estimate {
        Estimate { xy_m: [x, y], height_m: 0.22 }
    }

    #[test]
    fn matching_is_one_to_one_and_closest_first() {
        // Two spears 10 mm apart, two targets: the closer pair is taken first, the other
        // spear gets the other target even though it is closer to the first one.
        let spears = [[0.0, 0.0], [0.010, 0.0]];
        let targets = [est(0.009, 0.0), est(-0.004, 0.0)];
        assert_eq!(match_estimates(&spears, &targets, MATCH_RADIUS_M), vec![Some(1), Some(0)]);
        // Out of radius: no match.
        assert_eq!(match_estimates(&[[0.0, 0.0]], &[est(0.0, 0.016)], MATCH_RADIUS_M), vec![None]);
        // One target cannot serve two spears.
        assert_eq!(match_estimates(&spears, &[est(0.005, 0.0)], MATCH_RADIUS_M).iter().flatten().count(), 1);
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&v, 1.0), 100.0);
        assert_eq!(percentile(&[7.0], 0.99), 7.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
    }

    #[test]
    fn scores_against_a_generated_bed() {
        let bed = scenes::generate(&scenes::BedParams { length_m: 2.0, ..scenes::BedParams::default() }, 3).expect("bed");
        let h: Vec<&scenes::Spear> = bed.spears.iter().filter(|s| s.harvestable).collect();
        assert!(h.len() >= 2, "bed needs harvestable spears");
        // Every harvestable spear found 3 mm off in x with its true height + 4 mm, plus
        // one target far from any spear.
        let mut targets: Vec<Estimate> = h
            .iter()
            .map(|s| Estimate { xy_m: [f64::from(s.base_m.x) + 0.003, f64::from(s.base_m.y)], height_m: f64::from(s.height_m) + 0.004 })
            .collect();
        targets.push(est(-5.0, 0.0));
        let tracks = [est(-5.0, 0.0), Estimate { xy_m: targets[0].xy_m, height_m: 0.2 }];
        let (r, of) = score("pipeline", &bed, &targets, &tracks, &[10.0, 20.0]);
        assert_eq!(r.recall, 1.0);
        assert!((r.precision - h.len() as f64 / (h.len() + 1) as f64).abs() < 1e-12);
        assert!((r.localisation_rmse_mm.expect("rmse") - 3.0).abs() < 1e-3, "{r:?}");
        assert!((r.height_rmse_mm.expect("rmse") - 4.0).abs() < 1e-3, "{r:?}");
        assert_eq!(r.false_tracks, 1);
        assert_eq!(r.latency_ms_median, 10.0);
        assert_eq!(of.iter().flatten().count(), h.len());
        // Nothing found: recall 0, precision 0, no RMSE (null, not NaN).
        let (r, _) = score("pipeline", &bed, &[], &[], &[]);
        assert_eq!((r.recall, r.precision, r.localisation_rmse_mm), (0.0, 0.0, None));
    }
}
