//! Latency figures: order statistics and a fixed-bin histogram, in microseconds.
use serde::Serialize;

/// Upper edges of the histogram bins [us]; the last bin takes everything above.
pub const BIN_EDGES_US: [f64; 16] = [
    1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0, 20000.0,
    50000.0, 100000.0,
];

/// One histogram bin: samples in (`lower_us`, `upper_us`]; `upper_us` None = unbounded (fields
/// in the order of their names).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Bin {
    pub count: u64,
    pub lower_us: f64,
    pub upper_us: Option<f64>,
}

/// The distribution of one latency (its fields in the order of their names, as timing.json's
/// keys stand).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Latency {
    pub count: u64,
    pub histogram: Vec<Bin>,
    pub max: f64,
    pub mean: f64,
    pub min: f64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
}

/// The q-quantile (0..=1) of sorted values, nearest rank.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

impl Latency {
    /// Figures of `samples_us` (any order).
    pub fn of(samples_us: &[f64]) -> Latency {
        let mut v: Vec<f64> = samples_us
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let mut histogram: Vec<Bin> = (0..=BIN_EDGES_US.len())
            .map(|i| Bin {
                lower_us: if i == 0 { 0.0 } else { BIN_EDGES_US[i - 1] },
                upper_us: BIN_EDGES_US.get(i).copied(),
                count: 0,
            })
            .collect();
        for &x in &v {
            let i = BIN_EDGES_US
                .iter()
                .position(|&e| x <= e)
                .unwrap_or(BIN_EDGES_US.len());
            histogram[i].count += 1;
        }
        let empty = v.is_empty();
        let nan_if = |x: f64| if empty { f64::NAN } else { x };
        Latency {
            count: v.len() as u64,
            min: nan_if(v.first().copied().unwrap_or(0.0)),
            p50: quantile(&v, 0.5),
            p99: quantile(&v, 0.99),
            p999: quantile(&v, 0.999),
            max: nan_if(v.last().copied().unwrap_or(0.0)),
            mean: nan_if(v.iter().sum::<f64>() / v.len().max(1) as f64),
            histogram,
        }
    }

    /// "p50 X us, p99 Y us, max Z us (n samples)".
    pub fn line(&self) -> String {
        if self.count == 0 {
            return "no samples".to_string();
        }
        format!(
            "p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us ({} samples)",
            self.p50, self.p99, self.p999, self.max, self.count
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_bins_follow_nearest_rank() {
        let v: Vec<f64> = (1..=1000).map(|i| i as f64).collect();
        let l = Latency::of(&v);
        assert_eq!(l.count, 1000);
        assert_eq!(l.min, 1.0);
        assert_eq!(l.p50, 500.0);
        assert_eq!(l.p99, 990.0);
        assert_eq!(l.p999, 999.0);
        assert_eq!(l.max, 1000.0);
        assert_eq!(l.histogram.iter().map(|b| b.count).sum::<u64>(), 1000);
        assert_eq!(l.histogram[0].count, 1); // (0, 1]
        assert_eq!(l.histogram[9].count, 500); // (500, 1000]
        let e = Latency::of(&[]);
        assert_eq!(e.count, 0);
        assert!(e.p99.is_nan());
        assert_eq!(e.line(), "no samples");
    }
}
