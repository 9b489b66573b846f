//! What the pipeline reports of a track: [`TrackRecord`], the estimate that `tracks.json`
//! lists (`harvest-twin perceive`), and [`TrackReport`], that record with the track's
//! status flags as each [`crate::Pipeline::step`] returns it.

use crate::decision::HarvestTarget;
use crate::tracking::Track;
use serde::Serialize;

/// A track's estimate at one step, rig ground frame: one entry of `tracks.json`'s
/// `tracks` (fields serialised in this order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackRecord {
    /// Track id.
    pub track_id: u64,
    /// Associated detections m_h.
    pub length: u32,
    /// (x, y, l), m.
    pub state: [f64; 3],
    /// 3x3 covariance, row-major, m^2.
    pub covariance: [[f64; 3]; 3],
}

impl TrackRecord {
    /// The record of a live track.
    #[must_use]
    pub fn of(track: &Track) -> Self {
        let s = track.estimate.state();
        let c = track.estimate.covariance();
        Self {
            track_id: track.id,
            length: track.length,
            state: [s[0], s[1], s[2]],
            covariance: std::array::from_fn(|r| std::array::from_fn(|k| c[(r, k)])),
        }
    }
}

/// A track as reported by a step: its [`TrackRecord`] (whose fields read through, e.g.
/// `report.track_id`) and its status. Serialises as the record's fields followed by
/// `valid`, `in_view`, `targeted`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackReport {
    /// The estimate.
    #[serde(flatten)]
    pub record: TrackRecord,
    /// Valid (m_h reached).
    pub valid: bool,
    /// In the region of interest.
    pub in_view: bool,
    /// Marked for harvest.
    pub targeted: bool,
}

impl std::ops::Deref for TrackReport {
    type Target = TrackRecord;

    fn deref(&self) -> &TrackRecord {
        &self.record
    }
}

impl TrackReport {
    /// The report of a live track.
    #[must_use]
    pub fn of(track: &Track) -> Self {
        Self { record: TrackRecord::of(track), valid: track.valid, in_view: track.in_view, targeted: track.targeted }
    }

    /// The track's current estimate as a harvest mark at `frame` / `t_s` (for drawing
    /// the targeted tracks of a step), cut point `cut_height_m` above the ground.
    #[must_use]
    pub fn as_harvest_target(&self, frame: u64, t_s: f64, cut_height_m: f64) -> HarvestTarget {
        let [x, y, l] = self.state;
        HarvestTarget { track_id: self.track_id, frame, t_s, x_m: x, y_m: y, height_m: l, cut_point_m: [x, y, cut_height_m] }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn record() -> TrackRecord {
        TrackRecord { track_id: 7, length: 3, state: [0.5, -0.25, 0.2], covariance: [[1e-6, 0.0, 0.0], [0.0, 2e-6, 0.0], [0.0, 0.0, 3e-6]] }
    }

    /// The field names and order of `tracks.json`'s tracks before the record was shared.
    #[test]
    fn a_record_serialises_as_the_tracks_json_entry() {
        let json = serde_json::to_string(&record()).unwrap();
        assert_eq!(
            json,
            r#"{"track_id":7,"length":3,"state":[0.5,-0.25,0.2],"covariance":[[1e-6,0.0,0.0],[0.0,2e-6,0.0],[0.0,0.0,3e-6]]}"#
        );
    }

    #[test]
    fn a_report_serialises_as_its_record_then_its_flags() {
        let r = TrackReport { record: record(), valid: true, in_view: false, targeted: true };
        let json = serde_json::to_string_pretty(&r).unwrap();
        let record = serde_json::to_string_pretty(&record()).unwrap();
        let expected = format!("{},\n  \"valid\": true,\n  \"in_view\": false,\n  \"targeted\": true\n}}", record.trim_end_matches("\n}"));
        assert_eq!(json, expected);
    }
}
