//! Order statistics shared by the stages: the median of a list of samples.
//!
//! Two conventions are in use and both are kept, each under its own name, so that every
//! caller computes exactly what it computed before: [`median`] averages the two middle
//! values of an even-length list (the timing summary, the flow's robust spread), while
//! [`upper_median`] takes the upper one of them (the online calibration's image-flow and
//! ground-shift estimates). Both sort with [`f64::total_cmp`], so NaN is ordered too:
//! positive NaNs after +∞, negative NaNs before −∞, and a NaN can be the result when
//! enough of them are present. Both return `None` on an empty list and never panic.

/// The median of `v`: the middle value for an odd length, the mean of the two middle
/// values for an even length; `None` when `v` is empty. Sorts `v` in place
/// ([`f64::total_cmp`], see the module docs for NaN).
#[must_use]
pub fn median(v: &mut [f64]) -> Option<f64> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// The upper median of `v`: element `len / 2` of the sorted list (the middle value for
/// an odd length, the upper of the two middle values for an even one, no averaging);
/// `None` when `v` is empty. Sorts `v` in place ([`f64::total_cmp`]).
#[must_use]
pub fn upper_median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_averages_the_middle_pair_and_upper_median_takes_the_upper() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(upper_median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(upper_median(&mut [4.0, 1.0, 3.0, 2.0]), Some(3.0));
    }

    #[test]
    fn an_empty_list_has_no_median() {
        assert_eq!(median(&mut []), None);
        assert_eq!(upper_median(&mut []), None);
    }

    #[test]
    fn nan_sorts_after_infinity() {
        assert_eq!(median(&mut [f64::NAN, 1.0, f64::INFINITY]), Some(f64::INFINITY));
        assert!(upper_median(&mut [f64::NAN, 1.0]).is_some_and(f64::is_nan));
    }
}
