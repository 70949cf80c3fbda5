//! `summary.json` from the lines of `samples.jsonl`: per arm and figure the p50, p95, p99 and
//! max, the failures; each arm against the first, sample by sample (paired); the worst samples
//! by position error with the command that replays each. A function of the lines alone, so one
//! run and the merge of its shards give the same bytes.
use std::collections::BTreeMap;

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};
use serde_json::{Map, Value};

use super::fault_summary::{faults, FaultSummary};
use super::records::{figure_of, CampaignMeta, LineRead, MetaRead, SampleLine};
use super::stats::{num, percentile, spearman};

/// `summary.json`. Fields are declared in the order of their names (the file's order).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The arm names in the spec's order (the first is the reference of `paired`).
    pub arm_order: Vec<String>,
    /// Per arm: its figures' percentiles and its failures.
    pub arms: BTreeMap<String, ArmSummary>,
    pub faults: FaultSummary,
    /// Per later arm, `"ARM vs FIRST"`: the paired comparison.
    pub paired: BTreeMap<String, Paired>,
    pub pareto: Pareto,
    pub samples: usize,
    pub seed: u64,
    pub spec: String,
    pub spec_hash: String,
    /// [`super::records::VERSION`].
    pub version: u32,
    /// Per arm, the 10 worst samples by [`RANK_FIGURE`].
    pub worst: BTreeMap<String, Vec<WorstSample>>,
    pub worst_figure: WorstFigure,
}

/// One arm over the campaign.
#[derive(Debug, Clone, Serialize)]
pub struct ArmSummary {
    /// The samples where the arm failed (or has no entry).
    pub failures: usize,
    /// Per figure (dotted name), its percentiles over the samples.
    pub figures: BTreeMap<String, Percentiles>,
}

/// Nearest-rank percentiles of one figure (none where not finite).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    pub max: Option<f64>,
    pub p50: Option<f64>,
    pub p95: Option<f64>,
    pub p99: Option<f64>,
}

/// One later arm against the first, sample by sample.
#[derive(Debug, Clone, Serialize)]
pub struct Paired {
    /// Per lower-is-better figure.
    pub figures: BTreeMap<String, PairedFigure>,
    pub main_figures: [&'static str; 5],
    /// The samples where the arm is worse than the first on any of [`MAIN_FIGURES`].
    pub worse_on_any_main_figure: usize,
}

/// One figure of a paired comparison.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PairedFigure {
    /// The samples where the arm is lower than the first.
    pub better: u64,
    /// The samples where it is higher (or not a number where the first is).
    pub worse: u64,
    /// The sample of `worst_ratio`.
    pub worst_index: Option<u64>,
    /// The largest ratio arm / first over the samples.
    pub worst_ratio: Option<f64>,
}

/// One of an arm's worst samples, with the command that replays it.
#[derive(Debug, Clone)]
pub struct WorstSample {
    pub failed: Option<bool>,
    pub index: u64,
    /// Its [`RANK_FIGURE`].
    pub figure: Option<f64>,
    pub reason: Option<String>,
    pub replay: String,
}

impl Serialize for WorstSample {
    /// The fields by name, the ranked figure under its own name ([`RANK_FIGURE`]).
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(5))?;
        m.serialize_entry("failed", &self.failed)?;
        m.serialize_entry("index", &self.index)?;
        m.serialize_entry(RANK_FIGURE, &self.figure)?;
        m.serialize_entry("reason", &self.reason)?;
        m.serialize_entry("replay", &self.replay)?;
        m.end()
    }
}

/// The worst figure and the dispersed scalar that explains it best ([`worst_figure`]).
#[derive(Debug, Clone, Serialize)]
pub struct WorstFigure {
    pub arm: String,
    pub figure: String,
    pub parameter: Option<String>,
    pub spearman: Option<f64>,
    pub worst_ratio: Option<f64>,
}

/// The Pareto comparison of the arms ([`DOMINANCE_RULE`]).
#[derive(Debug, Clone, Serialize)]
pub struct Pareto {
    pub arms: BTreeMap<String, ParetoArm>,
    pub figures: [&'static str; 2],
    /// The arms nothing dominates.
    pub front: Vec<String>,
    pub rule: &'static str,
}

/// One arm of the Pareto comparison.
#[derive(Debug, Clone, Serialize)]
pub struct ParetoArm {
    pub dominated_by: Vec<String>,
    pub dominates: Vec<String>,
    /// Per figure of [`PARETO_FIGURES`], under its name.
    #[serde(flatten)]
    pub bands: BTreeMap<&'static str, Band>,
}

/// The p5, p50 and p95 of one figure.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Band {
    pub p5: Option<f64>,
    pub p50: Option<f64>,
    pub p95: Option<f64>,
}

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
pub fn figures(entry: &Map<String, Value>) -> Vec<(String, f64)> {
    let mut v = Vec::new();
    for (k, x) in entry.iter().filter(|(k, _)| !k.starts_with("fault")) {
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
pub fn column<L: LineRead>(lines: &[L], arm: &str, figure: &str) -> Vec<f64> {
    lines
        .iter()
        .map(|l| figure_of(l.arm(arm), figure))
        .collect()
}

/// The arm names in the spec's order (the first is the reference of the paired comparison).
pub fn arm_names(meta: &impl MetaRead) -> Vec<String> {
    meta.arm_names()
}

/// Per arm and figure: p50, p95, p99, max; failures.
fn per_arm(
    lines: &[SampleLine],
    arms: &[String],
    names: &[String],
) -> BTreeMap<String, ArmSummary> {
    let mut out = BTreeMap::new();
    for arm in arms {
        let mut figs = BTreeMap::new();
        for f in names {
            let mut c = column(lines, arm, f);
            c.sort_by(f64::total_cmp);
            let p = |q: f64| num(percentile(&c, q));
            figs.insert(
                f.clone(),
                Percentiles {
                    max: p(1.0),
                    p50: p(0.5),
                    p95: p(0.95),
                    p99: p(0.99),
                },
            );
        }
        let failures = lines
            .iter()
            .filter(|l| {
                l.arm(arm)
                    .and_then(|e| e.get("failed"))
                    .and_then(Value::as_bool)
                    .unwrap_or(true)
            })
            .count();
        out.insert(
            arm.clone(),
            ArmSummary {
                failures,
                figures: figs,
            },
        );
    }
    out
}

/// `arm` against `first` on figure `f`, sample by sample.
fn paired_figure(lines: &[SampleLine], arm: &str, first: &str, f: &str) -> PairedFigure {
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
            if worst.is_none_or(|(w, _)| r > w) {
                worst = Some((r, lines[k].index));
            }
        }
    }
    PairedFigure {
        better,
        worse,
        worst_index: worst.map(|(_, i)| i),
        worst_ratio: worst.and_then(|(r, _)| num(r)),
    }
}

/// Each later arm against the first, sample by sample: per lower-is-better figure the samples
/// where it is better, worse, and the worst ratio arm / first (with its sample).
fn paired(lines: &[SampleLine], arms: &[String], names: &[String]) -> BTreeMap<String, Paired> {
    let mut out = BTreeMap::new();
    let Some(first) = arms.first() else {
        return out;
    };
    for arm in &arms[1..] {
        let figures = names
            .iter()
            .filter(|f| lower_is_better(f))
            .map(|f| (f.clone(), paired_figure(lines, arm, first, f)))
            .collect();
        let worse_any = lines
            .iter()
            .filter(|l| {
                MAIN_FIGURES.iter().any(|f| {
                    let (x, y) = (figure_of(l.arm(arm), f), figure_of(l.arm(first), f));
                    x > y || (x.is_nan() && !y.is_nan())
                })
            })
            .count();
        out.insert(
            format!("{arm} vs {first}"),
            Paired {
                figures,
                main_figures: MAIN_FIGURES,
                worse_on_any_main_figure: worse_any,
            },
        );
    }
    out
}

/// The 10 worst samples per arm by [`RANK_FIGURE`], each with its replay command.
fn worst(lines: &[SampleLine], arms: &[String], spec: &str) -> BTreeMap<String, Vec<WorstSample>> {
    let mut out = BTreeMap::new();
    for arm in arms {
        let c = column(lines, arm, RANK_FIGURE);
        let mut order: Vec<usize> = (0..lines.len()).collect();
        // Largest first (NaN, a diverged run, before everything); ties by index.
        order.sort_by(|&i, &j| c[j].total_cmp(&c[i]).then(i.cmp(&j)));
        let list = order
            .iter()
            .take(10)
            .map(|&k| {
                let index = lines[k].index;
                let e = lines[k].arm(arm);
                WorstSample {
                    failed: e.and_then(|e| e.get("failed")).and_then(Value::as_bool),
                    index,
                    figure: num(c[k]),
                    reason: e
                        .and_then(|e| e.get("reason"))
                        .and_then(Value::as_str)
                        .map(str::to_string),
                    replay: super::replay_command(spec, index),
                }
            })
            .collect();
        out.insert(arm.clone(), list);
    }
    out
}

/// The dispersed values of every line as numbers, one column per scalar (arrays element by
/// element as `key[i]`, booleans as 0/1); keys of text values are left out.
pub fn param_columns<L: LineRead>(lines: &[L], meta: &impl MetaRead) -> Vec<(String, Vec<f64>)> {
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    let as_num = |v: Option<&Value>| match v {
        Some(Value::Bool(b)) => Some(*b as u8 as f64),
        v => v.and_then(Value::as_f64),
    };
    for key in meta.dispersion_keys() {
        match lines.first().and_then(|l| l.param(&key)) {
            Some(Value::Array(a)) => {
                for i in 0..a.len() {
                    let c: Vec<f64> = lines
                        .iter()
                        .map(|l| as_num(l.param(&key).and_then(|v| v.get(i))).unwrap_or(f64::NAN))
                        .collect();
                    cols.push((format!("{key}[{i}]"), c));
                }
            }
            v if as_num(v).is_some() => {
                let c = lines
                    .iter()
                    .map(|l| as_num(l.param(&key)).unwrap_or(f64::NAN))
                    .collect();
                cols.push((key, c));
            }
            _ => {}
        }
    }
    cols
}

/// The worst figure (the main figure of a later arm with the largest worst ratio against the
/// first arm; with one arm, the first arm's position error) and the dispersed scalar whose rank
/// correlation with it is the largest in magnitude.
pub fn worst_figure(
    paired: &BTreeMap<String, Paired>,
    lines: &[SampleLine],
    meta: &CampaignMeta,
) -> WorstFigure {
    let arms = &meta.arms;
    let mut pick = (
        arms.first().cloned().unwrap_or_default(),
        RANK_FIGURE.to_string(),
        None,
    );
    let mut best = f64::NEG_INFINITY;
    for arm in arms.iter().skip(1) {
        let key = format!("{arm} vs {}", arms[0]);
        for f in MAIN_FIGURES {
            let ratio = paired
                .get(&key)
                .and_then(|p| p.figures.get(f))
                .and_then(|p| p.worst_ratio);
            if let Some(r) = ratio {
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
    WorstFigure {
        arm,
        figure,
        parameter: explained.as_ref().map(|(n, _)| n.clone()),
        spearman: explained.and_then(|(_, r)| num(r)),
        worst_ratio: ratio.and_then(num),
    }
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
fn pareto(lines: &[SampleLine], arms: &[String]) -> Pareto {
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
    let mut per = BTreeMap::new();
    let mut front = Vec::new();
    for (i, arm) in arms.iter().enumerate() {
        let names = |keep: &dyn Fn(usize) -> bool| -> Vec<String> {
            (0..arms.len())
                .filter(|&j| j != i && keep(j))
                .map(|j| arms[j].clone())
                .collect()
        };
        let dominated_by = names(&|j| dominates(median(j), median(i)));
        let dominates = names(&|j| dominates(median(i), median(j)));
        if dominated_by.is_empty() {
            front.push(arm.clone());
        }
        let band = |s: [f64; 3]| Band {
            p5: num(s[0]),
            p50: num(s[1]),
            p95: num(s[2]),
        };
        let bands = (0..2)
            .map(|k| (PARETO_FIGURES[k], band(stats[i][k])))
            .collect();
        per.insert(
            arm.clone(),
            ParetoArm {
                dominated_by,
                dominates,
                bands,
            },
        );
    }
    Pareto {
        arms: per,
        figures: PARETO_FIGURES,
        front,
        rule: DOMINANCE_RULE,
    }
}

/// `summary.json` of the campaign `meta` from its lines (in index order).
pub fn summarize(meta: &CampaignMeta, lines: &[SampleLine]) -> Summary {
    let arms = meta.arms.clone();
    let names: Vec<String> = lines
        .first()
        .and_then(|l| arms.first().and_then(|a| l.arm(a)).map(figures))
        .unwrap_or_default()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    let paired = paired(lines, &arms, &names);
    let worst_figure = worst_figure(&paired, lines, meta);
    Summary {
        arms: per_arm(lines, &arms, &names),
        faults: faults(lines, &arms),
        paired,
        pareto: pareto(lines, &arms),
        samples: lines.len(),
        seed: meta.seed,
        spec: meta.spec.clone(),
        spec_hash: meta.spec_hash.clone(),
        version: super::records::VERSION,
        worst: worst(lines, &arms, &meta.spec),
        worst_figure,
        arm_order: arms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// The campaign of `arms` dispersing `dispersion`.
    fn meta(arms: &[&str], dispersion: &[&str]) -> CampaignMeta {
        CampaignMeta {
            arm_flies: BTreeMap::new(),
            arms: arms.iter().map(|a| a.to_string()).collect(),
            dispersion: dispersion.iter().map(|a| a.to_string()).collect(),
            samples: 5,
            seed: 3,
            shard: super::super::records::ShardRecord::whole(5),
            spec: "s.toml".into(),
            spec_hash: "00000000000000ab".into(),
            version: super::super::records::VERSION,
        }
    }

    /// A line whose arms have the given position error and ISV.
    fn line(index: u64, arms: &[(&str, f64, f64)]) -> SampleLine {
        let mut a = Map::new();
        for (name, pos, isv) in arms {
            a.insert(
                name.to_string(),
                json!({"position_error": {"ss_max_abs": pos}, "isv": isv, "failed": false}),
            );
        }
        serde_json::from_value(
            json!({"index": index, "params": {}, "sensor_seed": 0, "arms": a,
                                      "version": 1}),
        )
        .unwrap()
    }

    #[test]
    fn dominance_is_on_both_medians_and_names_the_dominating_arms() {
        // Medians: pd (0.3 m, 14), tight (4 mm, 50), soft (10 mm, 5.5), softer (16 mm, 4.3),
        // wasteful (10 mm, 9: worse than soft on ISV, equal on position), twin (= soft).
        let arms = ["pd", "tight", "soft", "softer", "wasteful", "twin"];
        let lines: Vec<SampleLine> = (0..5)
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
        let summary = serde_json::to_value(summarize(&meta(&arms, &[]), &lines)).unwrap();
        let p = &summary["pareto"];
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
    fn the_files_hold_their_keys_in_name_order_as_before_they_were_typed() {
        // The records are written from structs; a field declared out of order would move the
        // bytes of summary.json, campaign.json and samples.jsonl (built from sorted JSON maps).
        let arm = |pos: f64, detected: Value| {
            json!({"position_error": {"ss_max_abs": pos, "ss_max": pos}, "isv": 2.0 * pos,
                   "peak_thrust": 0.5, "peak_tether_error_norm": 0.1,
                   "peak_position_error_norm": 3.0 * pos, "failed": pos > 0.3,
                   "reason": "r", "fault_detected_at": detected, "false_alarm": false,
                   "deployment_held": 1.0})
        };
        let lines: Vec<SampleLine> = (0..4u64)
            .map(|k| {
                let x = 0.1 * (k + 1) as f64;
                serde_json::from_value(json!({
                    "index": k, "sensor_seed": 9 + k, "version": 1,
                    "params": {"faults.kind": if k % 2 == 0 { "reel_jam" } else { "thruster_lost" },
                               "faults.time": 20.0, "plant.m": 45.0 + k as f64,
                               "initial.position_offset": [x, -x]},
                    "arms": {"pd": arm(x, json!(25.0)), "sac": arm(0.5 * x, Value::Null)},
                    "fault_bound": {"inside": k < 2, "need": x,
                                    // No limit: not finite, null in the line.
                                    "have": if k == 3 { Value::Null } else { json!(0.25) },
                                    "unit": "m/s^2", "what": "thrust"}
                }))
                .unwrap()
            })
            .collect();
        let meta = meta(&["pd", "sac"], &["plant.m", "initial.position_offset"]);
        let summary = summarize(&meta, &lines);
        assert_eq!(summary.faults.kinds["reel_jam"].arms["pd"].detected, 2);
        assert_eq!(summary.worst_figure.parameter.as_deref(), Some("plant.m"));
        assert!(in_key_order(&summary), "summary.json");
        assert!(in_key_order(&meta), "campaign.json");
        assert!(in_key_order(&lines[0]), "a line of samples.jsonl");
    }

    /// Whether `v` writes the bytes of its JSON value (a map sorted by key).
    fn in_key_order<T: Serialize>(v: &T) -> bool {
        let sorted = serde_json::to_value(v).unwrap();
        serde_json::to_string_pretty(v).unwrap() == serde_json::to_string_pretty(&sorted).unwrap()
    }
}
