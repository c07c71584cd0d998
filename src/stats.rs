//! Summary statistics shared by evaluation, the surgery benchmark and the
//! suites' scorecards.

/// The value at quantile `q` in `[0, 1]` of `v` by nearest rank (index
/// `round((n - 1) q)` of a sorted copy); NaN when `v` is empty.
///
/// Every value counts: a non-finite one sorts by [`f64::total_cmp`]
/// (`+inf` above every number, NaN above `+inf`), so a failed episode
/// shows in the upper quantiles instead of vanishing from them.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let i = ((s.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    s[i]
}

/// The mean of `v`; 0 when `v` is empty.
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The median of `v`: the middle value of a sorted copy, or the mean of the
/// two middle values of an even count; NaN when `v` is empty.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::{mean, median, percentile};

    #[test]
    fn the_mean_and_the_median_of_odd_even_and_empty_samples() {
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
        assert_eq!(mean(&[]), 0.0);
        assert_eq!(median(&[5.0, 1.0, 4.0]), 4.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn nearest_rank_of_a_sorted_copy() {
        let v = [5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.95), 5.0);
        assert_eq!(percentile(&v, 0.25), 2.0);
        assert!(percentile(&[], 0.5).is_nan());
    }

    #[test]
    fn a_non_finite_value_stays_in_the_upper_quantiles() {
        let v = [1.0, f64::INFINITY, 2.0, 3.0];
        assert_eq!(percentile(&v, 1.0), f64::INFINITY);
        assert_eq!(percentile(&v, 0.5), 3.0, "index round(1.5) = 2");
        assert!(percentile(&[1.0, f64::NAN], 1.0).is_nan());
    }
}
