//! A search for the best fixed extra satellite gain ([`FixedGain`]) that brackets its optimum:
//! a kp x kd grid, widened where the best point sits on its edge, then refined around the best
//! point, until every neighbour of the best point has been flown and is no better, or the
//! neighbour beyond it is past the sampled loop's stability limit
//! ([`FixedGain::sampled_loop_stable`], flown too, to show it).
//!
//! `trainer eval` searches one scenario this way (criterion: the smallest steady-state
//! position error), `plant-sim campaign tune` a campaign's samples (criterion: the lowest
//! median ISV among the gains that meet a median position target), and a reel law's kp and kd
//! the same way (the pair read as [V/m], [V s/m], with the reel loop's stability limit:
//! `campaign::tune::reel`). The search knows none of them:
//! it takes a function that flies a batch of gains and a strict "better than" on what it
//! returns.
use serde_json::{json, Value};

use plant_sim::closed_loop::control::FixedGain;

/// Where the search starts and how far it may go.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSpec {
    /// The kp values of the first grid [s^-2], >= 0.
    pub kp: Vec<f64>,
    /// The kd values of the first grid [s^-1], >= 0.
    pub kd: Vec<f64>,
    /// Refinements: each inserts the geometric midpoints between the best gain and its
    /// neighbours on both axes, and flies the new neighbours.
    pub refine: u32,
    /// How many values the grid may grow by past each of its four edges.
    pub max_extend: u32,
}

/// One flown gain.
#[derive(Debug, Clone)]
pub struct Point<F> {
    pub gain: FixedGain,
    /// [`FixedGain::sampled_loop_stable`] at the scenario's PD gains and control period.
    pub stable: bool,
    pub figures: F,
}

/// What bounds the best gain in one direction along one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    /// The neighbour was flown and is no better.
    Worse,
    /// The neighbour is past the sampled loop's stability limit (flown: no better).
    Unstable,
    /// The best gain is 0 on this axis: no gain is lower (the optimum is on that constraint).
    Zero,
    /// Nothing was flown beyond: the grid's edge after its extensions. Not bracketed.
    Edge,
}

/// The bounds of the best gain: kp below and above, kd below and above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bracket {
    pub kp_below: Bound,
    pub kp_above: Bound,
    pub kd_below: Bound,
    pub kd_above: Bound,
}

impl Bracket {
    fn sides(&self) -> [(&'static str, Bound); 4] {
        [
            ("kp below", self.kp_below),
            ("kp above", self.kp_above),
            ("kd below", self.kd_below),
            ("kd above", self.kd_above),
        ]
    }

    /// True when no side is the grid's edge: the optimum is bracketed (interior, or against
    /// the stability limit).
    pub fn bracketed(&self) -> bool {
        self.sides().iter().all(|(_, b)| *b != Bound::Edge)
    }

    /// `interior`, `stability limit` or `not bracketed`.
    pub fn verdict(&self) -> &'static str {
        if !self.bracketed() {
            "not bracketed"
        } else if self.sides().iter().any(|(_, b)| *b == Bound::Unstable) {
            "stability limit"
        } else if self.sides().iter().any(|(_, b)| *b == Bound::Zero) {
            "zero gain"
        } else {
            "interior"
        }
    }

    /// One sentence for reports.
    pub fn sentence(&self) -> String {
        let list = |want: Bound| -> Vec<&'static str> {
            self.sides()
                .iter()
                .filter(|(_, b)| *b == want)
                .map(|(n, _)| *n)
                .collect()
        };
        match self.verdict() {
            "interior" => "interior: every neighbour (kp below and above, kd below and above) \
                           was flown and is no better"
                .to_string(),
            "stability limit" => format!(
                "on the stability limit: the neighbour {} is past the sampled loop's stability \
                 limit (flown, no better); the other neighbours were flown and are no better{}",
                list(Bound::Unstable).join(", "),
                if list(Bound::Zero).is_empty() {
                    String::new()
                } else {
                    format!(", and it is 0 on {}", list(Bound::Zero).join(", "))
                }
            ),
            "zero gain" => format!(
                "at zero gain: it is 0 on {} (no gain is lower: the optimum is on that \
                 constraint); every other neighbour was flown and is no better",
                list(Bound::Zero)
                    .iter()
                    .map(|s| s.trim_end_matches(" below"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            _ => format!(
                "not bracketed: the best gain is on the grid's edge ({}) after the extensions \
                 allowed; widen the grid there",
                list(Bound::Edge).join(", ")
            ),
        }
    }

    pub fn to_json(&self) -> Value {
        let b = |x: Bound| match x {
            Bound::Worse => "worse",
            Bound::Unstable => "unstable",
            Bound::Zero => "zero",
            Bound::Edge => "edge",
        };
        json!({
            "verdict": self.verdict(),
            "bracketed": self.bracketed(),
            "kp_below": b(self.kp_below), "kp_above": b(self.kp_above),
            "kd_below": b(self.kd_below), "kd_above": b(self.kd_above),
            "sentence": self.sentence(),
        })
    }
}

/// Every gain flown, the best one and what bounds it.
#[derive(Debug, Clone)]
pub struct SearchResult<F> {
    /// In the order they were flown (the first grid first).
    pub points: Vec<Point<F>>,
    /// Index of the best gain in `points`.
    pub best: usize,
    pub bracket: Bracket,
    /// The kp and kd values the grid holds at the end (sorted).
    pub kp_axis: Vec<f64>,
    pub kd_axis: Vec<f64>,
}

impl<F> SearchResult<F> {
    pub fn best(&self) -> &Point<F> {
        &self.points[self.best]
    }
}

/// `v` to 3 significant digits (gains a reader can type).
fn round3(v: f64) -> f64 {
    if v <= 0.0 || !v.is_finite() {
        return v;
    }
    let e = 2 - v.log10().floor() as i32;
    if e >= 0 {
        let scale = 10f64.powi(e);
        (v * scale).round() / scale
    } else {
        let scale = 10f64.powi(-e);
        (v / scale).round() * scale
    }
}

/// The point between `a` and `b` on a log axis (the arithmetic one when either is 0), to 3
/// significant digits.
fn midpoint(a: f64, b: f64) -> f64 {
    round3(if a <= 0.0 || b <= 0.0 {
        0.5 * (a + b)
    } else {
        (a * b).sqrt()
    })
}

fn insert(axis: &mut Vec<f64>, v: f64) {
    if !axis.contains(&v) {
        axis.push(v);
        axis.sort_by(f64::total_cmp);
    }
}

/// The values next to `v` on `axis` (below, above).
fn adjacent(axis: &[f64], v: f64) -> (Option<f64>, Option<f64>) {
    let i = axis.iter().position(|x| *x == v).expect("on the axis");
    (i.checked_sub(1).map(|j| axis[j]), axis.get(i + 1).copied())
}

/// The next value past the end of an axis, a step of the axis's last ratio (x2 for one
/// value); `None` below a 0.
fn beyond(axis: &[f64], above: bool) -> Option<f64> {
    let n = axis.len();
    if above {
        let hi = axis[n - 1];
        let ratio = if n >= 2 && axis[n - 2] > 0.0 {
            hi / axis[n - 2]
        } else {
            2.0
        };
        Some(round3(if hi > 0.0 { hi * ratio } else { 1.0 }))
    } else {
        let lo = axis[0];
        if lo <= 0.0 {
            return None;
        }
        let ratio = if n >= 2 { axis[1] / lo } else { 2.0 };
        Some(round3(lo / ratio))
    }
}

/// Searches for the best gain. `fly` flies a batch of gains (in any order, e.g. in
/// parallel) and returns their figures in the batch's order; `better(a, b)` is true when `a`
/// is strictly better than `b`; `stable` says whether a gain's sampled loop is stable. A
/// stable gain always beats an unstable one; ties keep the gain flown first.
pub fn search<F, E>(
    spec: &SearchSpec,
    stable: impl Fn(FixedGain) -> bool,
    mut fly: impl FnMut(&[FixedGain]) -> Result<Vec<F>, E>,
    better: impl Fn(&F, &F) -> bool,
) -> Result<SearchResult<F>, E> {
    let (mut kp_axis, mut kd_axis) = (clean_axis(&spec.kp), clean_axis(&spec.kd));
    let mut points: Vec<Point<F>> = Vec::new();
    let mut run = |gains: Vec<FixedGain>, points: &mut Vec<Point<F>>| -> Result<(), E> {
        let gains: Vec<FixedGain> = gains
            .into_iter()
            .filter(|g| !points.iter().any(|p| p.gain == *g))
            .fold(Vec::new(), |mut v, g| {
                if !v.contains(&g) {
                    v.push(g);
                }
                v
            });
        if gains.is_empty() {
            return Ok(());
        }
        let figures = fly(&gains)?;
        for (gain, figures) in gains.into_iter().zip(figures) {
            points.push(Point {
                gain,
                stable: stable(gain),
                figures,
            });
        }
        Ok(())
    };
    let grid: Vec<FixedGain> = kp_axis
        .iter()
        .flat_map(|&kp| kd_axis.iter().map(move |&kd| FixedGain { kp, kd }))
        .collect();
    run(grid, &mut points)?;
    // Extensions made past each edge: kp below, kp above, kd below, kd above.
    let mut extended = [0u32; 4];
    for level in 0..=spec.refine {
        // Fly the best gain's missing neighbours (widening the grid where it is on an edge)
        // until the best gain has them all.
        for _ in 0..64 {
            let b = points[best_of(&points, &better)].gain;
            widen(
                [&mut kp_axis, &mut kd_axis],
                b,
                &mut extended,
                spec.max_extend,
                &stable,
            );
            let missing = missing_neighbours(&points, &kp_axis, &kd_axis, b);
            if missing.is_empty() {
                break;
            }
            run(missing, &mut points)?;
        }
        if level < spec.refine {
            let b = points[best_of(&points, &better)].gain;
            for (axis, v) in [(&mut kp_axis, b.kp), (&mut kd_axis, b.kd)] {
                let (lo, hi) = adjacent(axis, v);
                for n in [lo, hi].into_iter().flatten() {
                    insert(axis, midpoint(n, v));
                }
            }
        }
    }
    let best = best_of(&points, &better);
    let bracket = bracket(&points, &kp_axis, &kd_axis, points[best].gain);
    Ok(SearchResult {
        points,
        best,
        bracket,
        kp_axis,
        kd_axis,
    })
}

/// The axis of the finite values >= 0 of `v`, sorted, each once; `[1]` when there is none.
fn clean_axis(v: &[f64]) -> Vec<f64> {
    let mut a: Vec<f64> = v
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x >= 0.0)
        .collect();
    a.sort_by(f64::total_cmp);
    a.dedup();
    if a.is_empty() {
        a.push(1.0);
    }
    a
}

/// The best point by `better`, the first flown among equals. A gain past the stability limit
/// never wins over a stable one (its clamped limit cycle can look accurate, but no engineer
/// flies it).
fn best_of<F>(points: &[Point<F>], better: &impl Fn(&F, &F) -> bool) -> usize {
    let mut b = 0;
    for i in 1..points.len() {
        let (p, q) = (&points[i], &points[b]);
        if (p.stable && !q.stable) || (p.stable == q.stable && better(&p.figures, &q.figures)) {
            b = i;
        }
    }
    b
}

/// Widens the axes (kp, kd) past each edge the best gain `b` sits on, a step at a time, at
/// most `max_extend` times per edge (`extended` counts them: kp below, kp above, kd below, kd
/// above), never above a gain already unstable.
fn widen(
    [kp_axis, kd_axis]: [&mut Vec<f64>; 2],
    b: FixedGain,
    extended: &mut [u32; 4],
    max_extend: u32,
    stable: &impl Fn(FixedGain) -> bool,
) {
    for (k, above) in [false, true, false, true].into_iter().enumerate() {
        let on_kp = k < 2;
        let (axis, v) = if on_kp {
            (&mut *kp_axis, b.kp)
        } else {
            (&mut *kd_axis, b.kd)
        };
        let (lo, hi) = adjacent(axis, v);
        let at_edge = if above { hi.is_none() } else { lo.is_none() };
        if !at_edge {
            continue;
        }
        if extended[k] >= max_extend {
            // Past its extensions a lower edge still gets 0, the lowest gain there is.
            if !above && v > 0.0 {
                insert(axis, 0.0);
                extended[k] += 1;
            }
            continue;
        }
        // Never past a gain already unstable on that side.
        if above && !stable(b) {
            continue;
        }
        if let Some(x) = beyond(axis, above) {
            insert(axis, x);
            extended[k] += 1;
        }
    }
}

/// The gains next to `b` on the axes (and `b` itself) not flown yet.
fn missing_neighbours<F>(
    points: &[Point<F>],
    kp_axis: &[f64],
    kd_axis: &[f64],
    b: FixedGain,
) -> Vec<FixedGain> {
    let (kp_lo, kp_hi) = adjacent(kp_axis, b.kp);
    let (kd_lo, kd_hi) = adjacent(kd_axis, b.kd);
    let mut missing = Vec::new();
    for kp in [kp_lo, Some(b.kp), kp_hi].into_iter().flatten() {
        for kd in [kd_lo, Some(b.kd), kd_hi].into_iter().flatten() {
            let g = FixedGain { kp, kd };
            if !points.iter().any(|p| p.gain == g) {
                missing.push(g);
            }
        }
    }
    missing
}

/// What bounds the best gain `b` on each side of each axis.
fn bracket<F>(points: &[Point<F>], kp_axis: &[f64], kd_axis: &[f64], b: FixedGain) -> Bracket {
    let bound = |n: Option<f64>, on_kp: bool| -> Bound {
        let at = if on_kp { b.kp } else { b.kd };
        let Some(x) = n else {
            return if at == 0.0 { Bound::Zero } else { Bound::Edge };
        };
        let g = if on_kp {
            FixedGain { kp: x, kd: b.kd }
        } else {
            FixedGain { kp: b.kp, kd: x }
        };
        match points.iter().find(|p| p.gain == g) {
            Some(p) if !p.stable => Bound::Unstable,
            Some(_) => Bound::Worse,
            None => Bound::Edge,
        }
    };
    let (kp_lo, kp_hi) = adjacent(kp_axis, b.kp);
    let (kd_lo, kd_hi) = adjacent(kd_axis, b.kd);
    Bracket {
        kp_below: bound(kp_lo, true),
        kp_above: bound(kp_hi, true),
        kd_below: bound(kd_lo, false),
        kd_above: bound(kd_hi, false),
    }
}

/// The rule "the cheapest gain that is accurate enough": true when `a` = (position error,
/// ISV) is strictly better than `b` at the position `target` [m]. Among points whose position
/// error is at most the target, the lower ISV wins (ties: the lower position error); a point
/// meeting the target beats one missing it; among points missing it, the lower position error
/// wins (then the lower ISV). Non-finite values are the worst.
pub fn cheapest_meeting(a: [f64; 2], b: [f64; 2], target: f64) -> bool {
    let fin = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
    let ([pa, ia], [pb, ib]) = (a.map(fin), b.map(fin));
    match (pa <= target, pb <= target) {
        (true, true) => (ia, pa) < (ib, pb),
        (true, false) => true,
        (false, true) => false,
        (false, false) => (pa, ia) < (pb, ib),
    }
}

/// `f` over `items` on `jobs` threads, results in the items' order.
pub fn par_map<T: Sync, R: Send>(items: &[T], jobs: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out: std::sync::Mutex<Vec<(usize, R)>> = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, items.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= items.len() {
                    return;
                }
                let r = f(&items[i]);
                out.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
            });
        }
    });
    let mut v = out.into_inner().unwrap_or_else(|e| e.into_inner());
    v.sort_by_key(|(i, _)| *i);
    v.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kp: &[f64], kd: &[f64], refine: u32) -> SearchSpec {
        SearchSpec {
            kp: kp.to_vec(),
            kd: kd.to_vec(),
            refine,
            max_extend: 4,
        }
    }

    /// A bowl in log gain space with its minimum at (kp0, kd0).
    fn bowl(kp0: f64, kd0: f64) -> impl Fn(&[FixedGain]) -> Result<Vec<f64>, ()> {
        move |g: &[FixedGain]| {
            Ok(g.iter()
                .map(|g| (g.kp / kp0).ln().powi(2) + (g.kd / kd0).ln().powi(2))
                .collect())
        }
    }

    #[test]
    fn an_interior_optimum_is_found_and_bracketed_by_flown_neighbours() {
        let r = search(
            &spec(&[1.0, 10.0, 100.0], &[1.0, 10.0, 100.0], 3),
            |_| true,
            bowl(7.0, 3.0),
            |a, b| a < b,
        )
        .unwrap();
        let b = r.best().gain;
        assert_eq!(r.bracket.verdict(), "interior", "{:?}", r.bracket);
        // Three refinements of a decade grid: within a factor 10^(1/16) of the minimum.
        assert!((b.kp / 7.0).ln().abs() < 0.16, "{b:?}");
        assert!((b.kd / 3.0).ln().abs() < 0.16, "{b:?}");
        for p in &r.points {
            assert!(r.best().figures <= p.figures);
        }
    }

    #[test]
    fn an_optimum_past_the_grid_is_reached_by_widening_it() {
        let r = search(
            &spec(&[1.0, 2.0, 4.0], &[1.0, 2.0], 0),
            |_| true,
            bowl(20.0, 0.3),
            |a, b| a < b,
        )
        .unwrap();
        assert_eq!(r.best().gain, FixedGain { kp: 16.0, kd: 0.25 });
        assert_eq!(r.bracket.verdict(), "interior");
        // Past its allowed extensions the search says so.
        let r = search(
            &SearchSpec {
                max_extend: 1,
                ..spec(&[1.0, 2.0, 4.0], &[1.0, 2.0], 0)
            },
            |_| true,
            bowl(20.0, 1.0),
            |a, b| a < b,
        )
        .unwrap();
        assert_eq!(r.best().gain.kp, 8.0);
        assert_eq!(r.bracket.kp_above, Bound::Edge);
        assert_eq!(r.bracket.verdict(), "not bracketed");
        assert!(
            r.bracket.sentence().contains("kp above"),
            "{}",
            r.bracket.sentence()
        );
    }

    #[test]
    fn an_optimum_against_the_stability_limit_is_said_to_be_there() {
        // Better and better with kd, until kd > 50 is unstable (and flown: much worse).
        let stable = |g: FixedGain| g.kd <= 50.0;
        let fly = |g: &[FixedGain]| -> Result<Vec<f64>, ()> {
            Ok(g.iter()
                .map(|g| {
                    if g.kd > 50.0 {
                        1e3
                    } else {
                        (g.kp / 5.0).ln().powi(2) - g.kd
                    }
                })
                .collect())
        };
        let r = search(
            &spec(&[1.0, 5.0, 25.0], &[1.0, 10.0], 0),
            stable,
            fly,
            |a, b| a < b,
        )
        .unwrap();
        assert_eq!(r.best().gain, FixedGain { kp: 5.0, kd: 10.0 });
        assert_eq!(r.bracket.kd_above, Bound::Unstable);
        assert_eq!(r.bracket.verdict(), "stability limit");
        assert!(
            r.points.iter().any(|p| !p.stable),
            "the unstable neighbour is flown"
        );
    }

    #[test]
    fn an_unstable_gain_never_wins_even_when_its_figures_are_better() {
        let stable = |g: FixedGain| g.kd <= 10.0;
        let fly = |g: &[FixedGain]| -> Result<Vec<f64>, ()> {
            Ok(g.iter().map(|g| (g.kp / 5.0).ln().powi(2) - g.kd).collect())
        };
        let r = search(
            &spec(&[1.0, 5.0, 25.0], &[1.0, 10.0, 100.0], 0),
            stable,
            fly,
            |a, b| a < b,
        )
        .unwrap();
        assert_eq!(r.best().gain, FixedGain { kp: 5.0, kd: 10.0 });
        assert_eq!(r.bracket.kd_above, Bound::Unstable);
    }

    #[test]
    fn an_optimum_at_zero_gain_is_reached_and_said_to_be_there() {
        // Lower kp is better all the way to 0; kd has an interior optimum.
        let fly = |g: &[FixedGain]| -> Result<Vec<f64>, ()> {
            Ok(g.iter().map(|g| g.kp + (g.kd / 3.0).ln().powi(2)).collect())
        };
        let r = search(
            &spec(&[1.0, 2.0, 4.0], &[1.0, 3.0, 9.0], 1),
            |_| true,
            fly,
            |a, b| a < b,
        )
        .unwrap();
        assert_eq!(r.best().gain, FixedGain { kp: 0.0, kd: 3.0 });
        assert_eq!(r.bracket.kp_below, Bound::Zero);
        assert_eq!(r.bracket.verdict(), "zero gain");
        assert!(r.bracket.bracketed());
        assert!(
            r.bracket
                .sentence()
                .starts_with("at zero gain: it is 0 on kp"),
            "{}",
            r.bracket.sentence()
        );
    }

    #[test]
    fn new_grid_values_have_3_significant_digits() {
        assert_eq!(midpoint(10.0, 100.0), 31.6);
        assert_eq!(midpoint(0.0, 3.0), 1.5);
        assert_eq!(beyond(&[1000.0, 3000.0, 10000.0], true), Some(33300.0));
        assert_eq!(beyond(&[1.0, 3.0], false), Some(0.333));
    }

    #[test]
    fn the_cheapest_gain_meeting_the_target_wins() {
        let t = 0.01;
        assert!(
            cheapest_meeting([0.009, 5.0], [0.005, 9.0], t),
            "both meet it: cheaper wins"
        );
        assert!(
            cheapest_meeting([0.009, 50.0], [0.02, 1.0], t),
            "meeting beats missing"
        );
        assert!(
            cheapest_meeting([0.015, 50.0], [0.02, 1.0], t),
            "none meets: closer wins"
        );
        assert!(
            cheapest_meeting([0.005, 5.0], [0.009, 5.0], t),
            "a tie: more accurate wins"
        );
        assert!(!cheapest_meeting([f64::NAN, 1.0], [0.02, 9.0], t));
        assert!(!cheapest_meeting([0.005, 5.0], [0.005, 5.0], t), "strict");
    }

    #[test]
    fn par_map_keeps_the_order() {
        let v: Vec<u64> = (0..100).collect();
        assert_eq!(
            par_map(&v, 3, |x| x * 2),
            v.iter().map(|x| x * 2).collect::<Vec<_>>()
        );
    }
}
