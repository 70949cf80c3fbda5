//! `summary.json` from the lines of `samples.jsonl`: per arm and figure the p50, p95, p99 and
//! max, the failures; each arm against the first, sample by sample (paired); the worst samples
//! by position error with the command that replays each. A function of the lines alone, so one
//! run and the merge of its shards give the same bytes.
use serde_json::{json, Map, Value};

/// The figure the worst samples are ranked by: the steady-state position error [m].
pub const RANK_FIGURE: &str = "position_error.ss_max_abs";

/// The main figures: CDF plots, the paired headline, the worst figure's scatter.
pub const MAIN_FIGURES: [&str; 5] = [
    "position_error.ss_max_abs",
    "tether_length_error.ss_max_abs",
    "velocity_error.ss_max_abs",
    "isv",
    "peak_thrust",
];

/// True for a figure where lower is better (magnitudes, peaks, ISV, counts); the signed band
/// ends and the elongation range are left out of the paired comparison.
pub fn lower_is_better(figure: &str) -> bool {
    figure.ends_with("max_abs")
        || figure.starts_with("peak_")
        || matches!(figure, "isv" | "clipped_commands" | "safe_mode_steps")
}

/// The figures of one arm's entry, flattened to dotted names (bands as `position_error.ss_max`).
pub fn figures(entry: &Value) -> Vec<(String, f64)> {
    let mut v = Vec::new();
    let Some(o) = entry.as_object() else { return v };
    for (k, x) in o.iter().filter(|(k, _)| !k.starts_with("fault")) {
        match x {
            Value::Object(sub) => {
                for (s, y) in sub {
                    v.push((format!("{k}.{s}"), y.as_f64().unwrap_or(f64::NAN)));
                }
            }
            Value::Number(n) if k != "samples" => {
                v.push((k.clone(), n.as_f64().unwrap_or(f64::NAN)))
            }
            Value::Null if k != "reason" => v.push((k.clone(), f64::NAN)),
            _ => {}
        }
    }
    v
}

/// One figure of one arm over every line (NaN where absent).
pub fn column(lines: &[Value], arm: &str, figure: &str) -> Vec<f64> {
    lines
        .iter()
        .map(|l| {
            let e = &l["arms"][arm];
            match figure.split_once('.') {
                Some((a, b)) => e[a][b].as_f64(),
                None => e[figure].as_f64(),
            }
            .unwrap_or(f64::NAN)
        })
        .collect()
}

/// Nearest-rank percentile of sorted values (NaN sorts last, so it counts as the worst).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// The arm names in the spec's order (the first is the reference of the paired comparison).
pub fn arm_names(meta: &Value) -> Vec<String> {
    meta["arms"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

/// Per arm and figure: p50, p95, p99, max; failures.
fn per_arm(lines: &[Value], arms: &[String], names: &[String]) -> Value {
    let mut out = Map::new();
    for arm in arms {
        let mut figs = Map::new();
        for f in names {
            let mut c = column(lines, arm, f);
            c.sort_by(f64::total_cmp);
            figs.insert(
                f.clone(),
                json!({"p50": num(percentile(&c, 0.5)), "p95": num(percentile(&c, 0.95)),
                       "p99": num(percentile(&c, 0.99)), "max": num(percentile(&c, 1.0))}),
            );
        }
        let failures = lines
            .iter()
            .filter(|l| l["arms"][arm]["failed"].as_bool().unwrap_or(true))
            .count();
        out.insert(arm.clone(), json!({"figures": figs, "failures": failures}));
    }
    Value::Object(out)
}

/// Each later arm against the first, sample by sample: per lower-is-better figure the samples
/// where it is better, worse, and the worst ratio arm / first (with its sample).
fn paired(lines: &[Value], arms: &[String], names: &[String]) -> Value {
    let mut out = Map::new();
    let Some(first) = arms.first() else {
        return Value::Object(out);
    };
    for arm in &arms[1..] {
        let mut figs = Map::new();
        for f in names.iter().filter(|f| lower_is_better(f)) {
            let (a, b) = (column(lines, arm, f), column(lines, first, f));
            let (mut better, mut worse) = (0u64, 0u64);
            let mut worst: Option<(f64, u64)> = None;
            for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                if x < y {
                    better += 1;
                } else if x > y || (x.is_nan() && !y.is_nan()) {
                    worse += 1;
                }
                if *y > 0.0 && x.is_finite() {
                    let r = x / y;
                    let idx = lines[k]["index"].as_u64().unwrap_or(k as u64);
                    if worst.is_none_or(|(w, _)| r > w) {
                        worst = Some((r, idx));
                    }
                }
            }
            figs.insert(
                f.clone(),
                json!({"better": better, "worse": worse,
                       "worst_ratio": worst.map_or(Value::Null, |(r, _)| num(r)),
                       "worst_index": worst.map(|(_, i)| i)}),
            );
        }
        let worse_any = lines
            .iter()
            .filter(|l| {
                MAIN_FIGURES.iter().any(|f| {
                    let v = |a: &str| {
                        let e = &l["arms"][a];
                        let (x, y) = f.split_once('.').unwrap_or((f, ""));
                        if y.is_empty() {
                            e[x].as_f64()
                        } else {
                            e[x][y].as_f64()
                        }
                        .unwrap_or(f64::NAN)
                    };
                    let (x, y) = (v(arm), v(first));
                    x > y || (x.is_nan() && !y.is_nan())
                })
            })
            .count();
        out.insert(
            format!("{arm} vs {first}"),
            json!({"figures": figs, "worse_on_any_main_figure": worse_any,
                   "main_figures": MAIN_FIGURES}),
        );
    }
    Value::Object(out)
}

/// The 10 worst samples per arm by [`RANK_FIGURE`], each with its replay command.
fn worst(lines: &[Value], arms: &[String], spec: &str) -> Value {
    let mut out = Map::new();
    for arm in arms {
        let c = column(lines, arm, RANK_FIGURE);
        let mut order: Vec<usize> = (0..lines.len()).collect();
        // Largest first (NaN, a diverged run, before everything); ties by index.
        order.sort_by(|&i, &j| c[j].total_cmp(&c[i]).then(i.cmp(&j)));
        let list: Vec<Value> = order
            .iter()
            .take(10)
            .map(|&k| {
                let idx = lines[k]["index"].as_u64().unwrap_or(k as u64);
                let e = &lines[k]["arms"][arm];
                json!({"index": idx, RANK_FIGURE: num(c[k]),
                       "failed": e["failed"], "reason": e.get("reason").cloned().unwrap_or(Value::Null),
                       "replay": super::replay_command(spec, idx)})
            })
            .collect();
        out.insert(arm.clone(), Value::Array(list));
    }
    Value::Object(out)
}

/// The dispersed values of every line as numbers, one column per scalar (arrays element by
/// element as `key[i]`, booleans as 0/1); keys of text values are left out.
pub fn param_columns(lines: &[Value], meta: &Value) -> Vec<(String, Vec<f64>)> {
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    let keys: Vec<String> = meta["dispersion"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    let as_num = |v: &Value| match v {
        Value::Bool(b) => Some(*b as u8 as f64),
        v => v.as_f64(),
    };
    for key in keys {
        let first = &lines
            .first()
            .map(|l| l["params"][&key].clone())
            .unwrap_or(Value::Null);
        match first {
            Value::Array(a) => {
                for i in 0..a.len() {
                    let c: Vec<f64> = lines
                        .iter()
                        .map(|l| as_num(&l["params"][&key][i]).unwrap_or(f64::NAN))
                        .collect();
                    cols.push((format!("{key}[{i}]"), c));
                }
            }
            v if as_num(v).is_some() => {
                let c = lines
                    .iter()
                    .map(|l| as_num(&l["params"][&key]).unwrap_or(f64::NAN))
                    .collect();
                cols.push((key, c));
            }
            _ => {}
        }
    }
    cols
}

fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0;
        for &k in &idx[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation of two columns (0 when either is constant).
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// The worst figure (the main figure of a later arm with the largest worst ratio against the
/// first arm; with one arm, the first arm's position error) and the dispersed scalar whose rank
/// correlation with it is the largest in magnitude.
pub fn worst_figure(summary_paired: &Value, lines: &[Value], meta: &Value) -> Value {
    let arms = arm_names(meta);
    let mut pick = (
        arms.first().cloned().unwrap_or_default(),
        RANK_FIGURE.to_string(),
        None,
    );
    let mut best = f64::NEG_INFINITY;
    for arm in arms.iter().skip(1) {
        let key = format!("{arm} vs {}", arms[0]);
        for f in MAIN_FIGURES {
            if let Some(r) = summary_paired[&key]["figures"][f]["worst_ratio"].as_f64() {
                if r > best {
                    best = r;
                    pick = (arm.clone(), f.to_string(), Some(r));
                }
            }
        }
    }
    let (arm, figure, ratio) = pick;
    let y = column(lines, &arm, &figure);
    let mut explained: Option<(String, f64)> = None;
    for (name, x) in param_columns(lines, meta) {
        let rho = spearman(&x, &y);
        if explained.as_ref().is_none_or(|(_, r)| rho.abs() > r.abs()) {
            explained = Some((name, rho));
        }
    }
    json!({"arm": arm, "figure": figure, "worst_ratio": ratio.map(num),
           "parameter": explained.as_ref().map(|(n, _)| n.clone()),
           "spearman": explained.map(|(_, r)| num(r))})
}

/// The two figures of the Pareto comparison: steady-state position error [m] against ISV
/// [m^2/s^3].
pub const PARETO_FIGURES: [&str; 2] = ["position_error.ss_max_abs", "isv"];

/// The dominance rule, as summary.json and report.md state it.
pub const DOMINANCE_RULE: &str = "arm A dominates arm B when A's median steady-state position \
    error and A's median ISV are both <= B's and at least one of them is < (a non-finite median \
    counts as the worst)";

/// A median for dominance: non-finite is the worst.
fn worst_if_nan(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}

/// True when medians `a` dominate medians `b` ([`DOMINANCE_RULE`]).
pub fn dominates(a: [f64; 2], b: [f64; 2]) -> bool {
    let (a, b) = (a.map(worst_if_nan), b.map(worst_if_nan));
    a[0] <= b[0] && a[1] <= b[1] && (a[0] < b[0] || a[1] < b[1])
}

/// Per arm: p5, p50 and p95 of the two Pareto figures, the arms that dominate it and those
/// it dominates (on the two medians); the front (the arms nothing dominates).
fn pareto(lines: &[Value], arms: &[String]) -> Value {
    let stats: Vec<[[f64; 3]; 2]> = arms
        .iter()
        .map(|arm| {
            PARETO_FIGURES.map(|f| {
                let mut c = column(lines, arm, f);
                c.sort_by(f64::total_cmp);
                [
                    percentile(&c, 0.05),
                    percentile(&c, 0.5),
                    percentile(&c, 0.95),
                ]
            })
        })
        .collect();
    let median = |i: usize| [stats[i][0][1], stats[i][1][1]];
    let mut per = Map::new();
    let mut front = Vec::new();
    for (i, arm) in arms.iter().enumerate() {
        let by: Vec<&String> = (0..arms.len())
            .filter(|&j| j != i && dominates(median(j), median(i)))
            .map(|j| &arms[j])
            .collect();
        let over: Vec<&String> = (0..arms.len())
            .filter(|&j| j != i && dominates(median(i), median(j)))
            .map(|j| &arms[j])
            .collect();
        if by.is_empty() {
            front.push(arm.clone());
        }
        let band = |s: [f64; 3]| json!({"p5": num(s[0]), "p50": num(s[1]), "p95": num(s[2])});
        per.insert(
            arm.clone(),
            json!({PARETO_FIGURES[0]: band(stats[i][0]), PARETO_FIGURES[1]: band(stats[i][1]),
                   "dominated_by": by, "dominates": over}),
        );
    }
    json!({"figures": PARETO_FIGURES, "rule": DOMINANCE_RULE, "arms": per, "front": front})
}

/// `summary.json` of the campaign `meta` from its lines (in index order).
pub fn summarize(meta: &Value, lines: &[Value]) -> Value {
    let arms = arm_names(meta);
    let names: Vec<String> = lines
        .first()
        .and_then(|l| arms.first().map(|a| figures(&l["arms"][a])))
        .unwrap_or_default()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    let spec = meta["spec"].as_str().unwrap_or("SPEC.toml");
    let paired = paired(lines, &arms, &names);
    let explained = worst_figure(&paired, lines, meta);
    json!({
        "spec": meta["spec"],
        "spec_hash": meta["spec_hash"],
        "seed": meta["seed"],
        "samples": lines.len(),
        "arm_order": arms,
        "arms": per_arm(lines, &arms, &names),
        "paired": paired,
        "pareto": pareto(lines, &arms),
        "worst": worst(lines, &arms, spec),
        "worst_figure": explained,
        "faults": faults(lines, &arms),
    })
}

/// Eq. (20)-(21)'s termination limits, crossed by `arm` on line `l`.
fn terminated(l: &Value, arm: &str) -> bool {
    let e = &l["arms"][arm];
    let over = |k: &str, limit: f64| e[k].as_f64().is_none_or(|v| v > limit);
    over("peak_tether_error_norm", super::fly::TETHER_LIMIT)
        || over("peak_position_error_norm", super::fly::SATELLITE_LIMIT)
}

/// Whether `arm` held the deployment on line `l` (a jammed reel: the report's
/// `deployment_held`), judged against the held reference from then on.
fn held(l: &Value, arm: &str) -> bool {
    l["arms"][arm].get("deployment_held").is_some()
}

/// The fault detector over the campaign: per arm the false alarms (a detection where no fault
/// was active) over every sample; and per fault kind the samples and, per arm, in how many the
/// fault was detected on its level, the median and largest delay from the fault to the
/// detection, how many crossed a termination limit, and how many crossed one where the first
/// arm did not; and how each sample ended: `lost` (a termination limit crossed, the same count
/// as `terminated`), `held` (not lost, the deployment held short) or `completed` (neither),
/// in all and split into the samples `inside` and `beyond` their fault's bound.
fn faults(lines: &[Value], arms: &[String]) -> Value {
    let mut false_alarms = Map::new();
    for arm in arms {
        let n = lines
            .iter()
            .filter(|l| l["arms"][arm]["false_alarm"].as_bool() == Some(true))
            .count();
        false_alarms.insert(arm.clone(), json!(n));
    }
    let kind_of = |l: &Value| {
        l["params"]["faults.kind"]
            .as_str()
            .unwrap_or("none")
            .to_string()
    };
    let mut kinds: Vec<String> = Vec::new();
    for l in lines {
        let k = kind_of(l);
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    let mut per_kind = Map::new();
    if lines
        .iter()
        .any(|l| l["params"].get("faults.kind").is_some())
    {
        for kind in &kinds {
            let of: Vec<&Value> = lines.iter().filter(|l| kind_of(l) == *kind).collect();
            let mut by_arm = Map::new();
            for arm in arms {
                let mut delays: Vec<f64> = of
                    .iter()
                    .filter_map(|l| {
                        let at = l["arms"][arm]["fault_detected_at"].as_f64()?;
                        Some(at - l["params"]["faults.time"].as_f64()?)
                    })
                    .collect();
                delays.sort_by(f64::total_cmp);
                let term = of.iter().filter(|l| terminated(l, arm)).count();
                let term_alone = of
                    .iter()
                    .filter(|l| terminated(l, arm) && !terminated(l, &arms[0]))
                    .count();
                let fa = of
                    .iter()
                    .filter(|l| l["arms"][arm]["false_alarm"].as_bool() == Some(true))
                    .count();
                // How the samples inside and beyond their fault's bound ended
                // (`fault_bound.inside` of the line, crate::closed_loop::fault_bound).
                let split = |inside: bool| {
                    let of: Vec<&&Value> = of
                        .iter()
                        .filter(|l| l["fault_bound"]["inside"].as_bool() == Some(inside))
                        .collect();
                    let lost = of.iter().filter(|l| terminated(l, arm)).count();
                    let held = of
                        .iter()
                        .filter(|l| !terminated(l, arm) && held(l, arm))
                        .count();
                    json!({"samples": of.len(), "completed": of.len() - lost - held,
                           "held": held, "lost": lost})
                };
                let held = of
                    .iter()
                    .filter(|l| !terminated(l, arm) && held(l, arm))
                    .count();
                by_arm.insert(
                    arm.clone(),
                    json!({
                        "inside": split(true),
                        "beyond": split(false),
                        "detected": delays.len(),
                        "detection_rate": if of.is_empty() || kind == "none" {
                            Value::Null
                        } else {
                            num(delays.len() as f64 / of.len() as f64)
                        },
                        "delay_p50": num(percentile(&delays, 0.5)),
                        "delay_max": num(percentile(&delays, 1.0)),
                        "terminated": term,
                        "terminated_where_first_did_not": term_alone,
                        "false_alarms": fa,
                        "completed": of.len() - term - held,
                        "held": held,
                        "lost": term,
                    }),
                );
            }
            per_kind.insert(kind.clone(), json!({"samples": of.len(), "arms": by_arm}));
        }
    }
    json!({"false_alarms": false_alarms, "kinds": per_kind})
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line whose arms have the given position error and ISV.
    fn line(index: u64, arms: &[(&str, f64, f64)]) -> Value {
        let mut a = Map::new();
        for (name, pos, isv) in arms {
            a.insert(
                name.to_string(),
                json!({"position_error": {"ss_max_abs": pos}, "isv": isv, "failed": false}),
            );
        }
        json!({"index": index, "params": {}, "arms": a})
    }

    #[test]
    fn dominance_is_on_both_medians_and_names_the_dominating_arms() {
        // Medians: pd (0.3 m, 14), tight (4 mm, 50), soft (10 mm, 5.5), softer (16 mm, 4.3),
        // wasteful (10 mm, 9: worse than soft on ISV, equal on position), twin (= soft).
        let arms = ["pd", "tight", "soft", "softer", "wasteful", "twin"];
        let lines: Vec<Value> = (0..5)
            .map(|k| {
                let s = 1.0 + 0.1 * (k as f64 - 2.0); // the median sample has s = 1
                line(
                    k,
                    &[
                        ("pd", 0.3 * s, 14.0 * s),
                        ("tight", 0.004 * s, 50.0 * s),
                        ("soft", 0.010 * s, 5.5 * s),
                        ("softer", 0.016 * s, 4.3 * s),
                        ("wasteful", 0.010 * s, 9.0 * s),
                        ("twin", 0.010 * s, 5.5 * s),
                    ],
                )
            })
            .collect();
        let meta = json!({"arms": arms, "dispersion": [], "spec": "s.toml"});
        let p = &summarize(&meta, &lines)["pareto"];
        let by = |a: &str| p["arms"][a]["dominated_by"].clone();
        assert_eq!(by("pd"), json!(["soft", "softer", "wasteful", "twin"]));
        assert_eq!(by("tight"), json!([]));
        assert_eq!(by("soft"), json!([]), "an equal twin does not dominate");
        assert_eq!(by("softer"), json!([]));
        assert_eq!(by("wasteful"), json!(["soft", "twin"]));
        assert_eq!(p["front"], json!(["tight", "soft", "softer", "twin"]));
        assert_eq!(p["arms"]["soft"]["dominates"], json!(["pd", "wasteful"]));
        let pos = &p["arms"]["pd"]["position_error.ss_max_abs"];
        assert!((pos["p50"].as_f64().unwrap() - 0.3).abs() < 1e-12);
        assert!((pos["p5"].as_f64().unwrap() - 0.3 * 0.8).abs() < 1e-12);
        assert!((pos["p95"].as_f64().unwrap() - 0.3 * 1.2).abs() < 1e-12);
        // A non-finite median is the worst: dominated by any finite arm.
        assert!(dominates([1.0, 1.0], [f64::NAN, 1.5]));
        assert!(!dominates([1.0, 1.0], [f64::NAN, 0.5]));
        assert!(!dominates([f64::NAN, 0.5], [1.0, 1.0]));
    }

    #[test]
    fn nearest_rank_percentiles_and_spearman() {
        let v: Vec<f64> = (1..=100).map(|x| x as f64).collect();
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&v, 0.95), 95.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&v, 1.0), 100.0);
        let sq: Vec<f64> = v.iter().map(|x| x * x).collect();
        assert!((spearman(&v, &sq) - 1.0).abs() < 1e-12);
        let neg: Vec<f64> = v.iter().map(|x| -x).collect();
        assert!((spearman(&v, &neg) + 1.0).abs() < 1e-12);
        assert_eq!(spearman(&v, &[1.0; 100]), 0.0);
    }
}
