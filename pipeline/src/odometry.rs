//! Wheel-encoder odometry, an optional input of stage 4a (see
//! [`crate::Pipeline::step_with_odometry`]).
//!
//! The tractor's ground speed varies (accelerations up to ~0.5 m/s², 0.3–2.5 m/s), so the
//! previous step's U_k is not a safe guess of this step's. A wheel encoder measures the
//! rig's travel along +x (the direction of travel) since the previous step; static ground
//! then moves by minus that travel in the rig frame: an [`Odometry`] of `travel_m` = d
//! says u_k ≈ -d. The pipeline uses it twice:
//! 1. as the optical flow's initial guess of u_k (v_k's guess stays the previous step's),
//!    instead of the previous step's displacement;
//! 2. fused with the flow's measurement along x ([`Odometry::fuse`]): inverse-variance
//!    weighting of the two, or the encoder's alone when the flow did not measure.
//!
//! The encoder says nothing across the bed: v_k and its variance stay the flow's.

use crate::flow::GroundMotion;

/// An odometry value that is not finite, or a negative standard deviation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid odometry `{field}` = {value} m ({reason})")]
pub struct OdometryError {
    /// The field (`travel_m` or `sigma_m`).
    pub field: &'static str,
    /// The value as given.
    pub value: f64,
    /// What it must be.
    pub reason: &'static str,
}

/// The wheel encoder's reading of one step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Odometry {
    /// The rig's travel along +x (the direction of travel) since the previous step, m.
    /// Static ground moves by `-travel_m` along x in the rig frame.
    pub travel_m: f64,
    /// The standard deviation of `travel_m`, m (>= 0; 0: an exact encoder, whose reading
    /// is used as is).
    pub sigma_m: f64,
}

impl Odometry {
    /// A validated reading.
    ///
    /// # Errors
    /// As [`Odometry::validate`].
    pub fn new(travel_m: f64, sigma_m: f64) -> Result<Self, OdometryError> {
        let o = Self { travel_m, sigma_m };
        o.validate()?;
        Ok(o)
    }

    /// Checks the reading: both values finite, the standard deviation not negative and
    /// its square (the variance the tracker adds) finite.
    ///
    /// # Errors
    /// [`OdometryError`] naming the first bad value.
    pub fn validate(&self) -> Result<(), OdometryError> {
        if !self.travel_m.is_finite() {
            return Err(OdometryError { field: "travel_m", value: self.travel_m, reason: "must be finite" });
        }
        let s = self.sigma_m;
        if !s.is_finite() || s < 0.0 {
            return Err(OdometryError { field: "sigma_m", value: s, reason: "must be finite and >= 0" });
        }
        if !(s * s).is_finite() {
            return Err(OdometryError { field: "sigma_m", value: s, reason: "its square, the variance, must be finite" });
        }
        Ok(())
    }

    /// The encoder's u_k: the displacement of static ground along x in the rig frame, m
    /// (minus the travel).
    #[must_use]
    pub fn ground_displacement_m(&self) -> f64 {
        -self.travel_m
    }

    /// The encoder's variance of u_k, m².
    #[must_use]
    pub fn variance_m2(&self) -> f64 {
        self.sigma_m * self.sigma_m
    }

    /// The flow's U_k fused with this reading along x (y, its variance and the point
    /// counts stay the flow's):
    /// - flow measured: inverse-variance weighting, u = (u_f/σ_f² + u_e/σ_e²) σ², with
    ///   σ² = 1/(1/σ_f² + 1/σ_e²); an exact encoder (σ_e = 0) gives u_e with variance 0
    ///   (and an exact flow, σ_f = 0, u_f with 0);
    /// - flow unmeasured (a fallback guess): u_e with variance σ_e².
    ///
    /// Either way the result is `measured`: U_k is a measurement (the encoder's at
    /// least), not a fallback guess. The tracker predicts with the displacement and the
    /// variance only, so an encoder-only U_k carries its honest σ_e² along x, while v_k
    /// keeps the flow fallback's inflated variance. `measured` also makes the pipeline
    /// keep U_k as the next step's guess, which the encoder's reading improves on the
    /// stale one. Whether the flow itself measured shows in `tracked_points` (below the
    /// flow's `min_tracked_points`).
    ///
    /// The reading should be valid ([`Odometry::validate`]; the pipeline checks it).
    #[must_use]
    pub fn fuse(&self, flow: &GroundMotion) -> GroundMotion {
        let (ue, ve) = (self.ground_displacement_m(), self.variance_m2());
        let (uf, vf) = (flow.displacement_m[0], flow.variance_m2[0]);
        let flow_usable = flow.measured && uf.is_finite() && vf.is_finite() && vf >= 0.0;
        let (u, var) = if !flow_usable || ve == 0.0 {
            (ue, ve)
        } else if vf == 0.0 {
            (uf, 0.0)
        } else {
            // The weighting, written so that no ratio overflows into inf / inf: the
            // encoder's weight σ_f²/(σ_f² + σ_e²) and the fused variance
            // σ_f² σ_e²/(σ_f² + σ_e²).
            let w_enc = 1.0 / (1.0 + ve / vf);
            (uf + w_enc * (ue - uf), vf / (1.0 + vf / ve))
        };
        GroundMotion {
            displacement_m: [u, flow.displacement_m[1]],
            variance_m2: [var, flow.variance_m2[1]],
            tracked_points: flow.tracked_points,
            seeded_points: flow.seeded_points,
            measured: true,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::float_cmp)]
    use super::*;

    fn flow(u: f64, var: f64, measured: bool) -> GroundMotion {
        GroundMotion { displacement_m: [u, 0.002], variance_m2: [var, 3e-6], tracked_points: 40, seeded_points: 40, measured }
    }

    #[test]
    fn fusion_weights_by_inverse_variance() {
        // σ_f² = 1e-6, σ_e² = 4e-6: weights 0.8 and 0.2, variance 0.8e-6.
        let m = Odometry::new(0.030, 0.002).unwrap().fuse(&flow(-0.031, 1e-6, true));
        assert!((m.displacement_m[0] - (-0.031 * 0.8 - 0.030 * 0.2)).abs() < 1e-15, "{m:?}");
        assert!((m.variance_m2[0] - 0.8e-6).abs() < 1e-18, "{m:?}");
        assert_eq!((m.displacement_m[1], m.variance_m2[1], m.tracked_points), (0.002, 3e-6, 40));
        assert!(m.measured);
    }

    #[test]
    fn an_exact_encoder_or_an_unmeasured_flow_gives_the_encoder() {
        let exact = Odometry::new(0.030, 0.0).unwrap();
        let m = exact.fuse(&flow(-0.031, 1e-6, true));
        assert_eq!((m.displacement_m[0], m.variance_m2[0]), (-0.030, 0.0));
        let noisy = Odometry::new(0.030, 0.002).unwrap();
        let m = noisy.fuse(&flow(0.0, 1e-4, false));
        assert_eq!((m.displacement_m[0], m.variance_m2[0]), (-0.030, 4e-6));
        assert!(m.measured && m.displacement_m[1] == 0.002);
        // An exact flow wins over a noisy encoder; a huge σ_e leaves the flow's.
        assert_eq!(noisy.fuse(&flow(-0.031, 0.0, true)).displacement_m[0], -0.031);
        let vague = Odometry::new(0.030, 1e150).unwrap().fuse(&flow(-0.031, 1e-6, true));
        assert_eq!((vague.displacement_m[0], vague.variance_m2[0]), (-0.031, 1e-6));
    }

    #[test]
    fn bad_readings_are_refused_by_name() {
        for (t, s, field) in [
            (f64::NAN, 0.0, "travel_m"),
            (f64::INFINITY, 0.0, "travel_m"),
            (0.03, -1e-3, "sigma_m"),
            (0.03, f64::NAN, "sigma_m"),
            (0.03, 1e200, "sigma_m"),
        ] {
            let e = Odometry::new(t, s).unwrap_err();
            assert_eq!(e.field, field);
            assert!(e.to_string().contains(field), "{e}");
        }
        assert!(Odometry::new(-0.01, 0.0).is_ok(), "reversing is a valid reading");
    }
}
