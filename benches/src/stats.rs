//! Percentiles by the nearest-rank method.

/// The p-quantile (0 < p <= 1) of sorted values: the smallest value with at least a
/// fraction p of the values at or below it. 0 for no values.
pub fn quantile_sorted(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Median, p99, p99.9 and max of unsorted values.
pub fn summary(values: &mut [u64]) -> Summary {
    values.sort_unstable();
    Summary {
        count: values.len(),
        p50: quantile_sorted(values, 0.5),
        p99: quantile_sorted(values, 0.99),
        p999: quantile_sorted(values, 0.999),
        max: values.last().copied().unwrap_or(0),
    }
}

/// Order statistics of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    pub count: usize,
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank() {
        let mut v: Vec<u64> = (1..=1000).rev().collect();
        let s = summary(&mut v);
        assert_eq!(
            (s.count, s.p50, s.p99, s.p999, s.max),
            (1000, 500, 990, 999, 1000)
        );
        assert_eq!(quantile_sorted(&[7], 0.5), 7);
        assert_eq!(quantile_sorted(&[], 0.5), 0);
    }
}
