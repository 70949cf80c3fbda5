//! Axis ranges and tick labels the figures share.

/// The range of the finite values of `series`, padded by 5 % of its span ((0, 1) without
/// one).
pub fn range(series: &[Vec<f64>]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in series.iter().flatten().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Decimals that tell apart the ticks of an axis spanning `span`.
pub fn tick_decimals(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 1;
    }
    (1.0 - span.log10().floor()).clamp(0.0, 6.0) as usize
}

/// A tick label with `decimals` decimals; never "-0.0" (a tick at zero reads "0").
pub fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".to_string()
    } else {
        s
    }
}

/// The range of the finite values of `ys`, padded by 5 % of its span (+-1 around a single
/// value, (0, 1) without one).
pub fn range_of(ys: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in ys.filter(|y| y.is_finite()) {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A plot axis: its low and high ends, and whether it is a log scale.
pub type Axis = (f64, f64, bool);

/// An axis range over the finite positive values, and whether a log scale helps (they span
/// more than a factor 10).
pub fn axis_range(v: impl Iterator<Item = f64>) -> Option<Axis> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if lo > hi || lo.is_nan() {
        return None;
    }
    let log = hi / lo > 10.0;
    Some(if log {
        (lo / 1.5, hi * 1.5, true)
    } else {
        let pad = 0.08 * (hi - lo).max(0.05 * hi);
        ((lo - pad).max(0.0), hi + pad, false)
    })
}

/// A log axis's tick: plain digits from 0.001 to 10 000 ("0.1", "1", "250"), else
/// scientific ("2e-5").
pub fn log_tick(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e4).contains(&v.abs()) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.into()
    }
}

/// The range of positive finite values, for a log axis; None when there are none.
pub fn positive_range(cols: &[Vec<f64>]) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in cols.iter().flatten().filter(|v| v.is_finite() && **v > 0.0) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    (lo <= hi).then(|| {
        if lo == hi {
            (lo * 0.5, hi * 2.0)
        } else {
            (lo / 1.2, hi * 1.2)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_tell_ticks_apart_and_never_read_minus_zero() {
        assert_eq!(tick_label(-0.0001, tick_decimals(2.0)), "0");
        assert_eq!(tick_label(-0.0, 1), "0");
        assert_eq!(tick_label(-0.2, tick_decimals(1.0)), "-0.2");
        assert_eq!(tick_label(50.0, tick_decimals(100.0)), "50");
        assert_eq!(tick_label(0.015, tick_decimals(0.02)), "0.015");
        assert_eq!(tick_decimals(f64::NAN), 1);
    }
}
