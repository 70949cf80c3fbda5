//! `report.md` of a campaign and its PNGs: the CDF of each main figure per arm, and the worst
//! figure against the dispersed parameter that explains it best (drawn by the `plots` crate).
use std::fmt::Write as _;
use std::path::Path;

use plots::distribution::{cdf_plot, scatter_plot};
use plots::pareto::{pareto_plot, ParetoPoint};
use plots::DynErr;
use serde_json::Value;

use super::chart::{param_unit, unit_of};
use super::summary::{arm_names, column, param_columns, MAIN_FIGURES, PARETO_FIGURES};

fn f(v: &Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.4}"))
}

/// Writes the PNGs into `out` and returns `report.md`.
pub fn report(
    out: &Path,
    meta: &Value,
    summary: &Value,
    lines: &[Value],
) -> Result<String, DynErr> {
    let arms = arm_names(meta);
    let mut md = String::new();
    writeln!(md, "# Campaign {}\n", meta["spec"].as_str().unwrap_or(""))?;
    writeln!(
        md,
        "{} samples, seed {}, spec hash {}; arms {} (each flies every sample; the later arms are \
         compared with `{}` sample by sample).\n",
        lines.len(),
        meta["seed"],
        meta["spec_hash"].as_str().unwrap_or(""),
        arms.iter()
            .map(|a| format!("`{a}`"))
            .collect::<Vec<_>>()
            .join(", "),
        arms.first().map_or("", |a| a.as_str())
    )?;
    figures_section(&mut md, summary, &arms, lines.len())?;
    faults_section(&mut md, summary, &arms, lines.len())?;
    paired_section(&mut md, summary, &arms, lines.len())?;
    pareto_section(&mut md, out, summary, &arms, lines.len())?;
    writeln!(md, "\n## CDFs\n")?;
    for fig in MAIN_FIGURES {
        let cols: Vec<Vec<f64>> = arms.iter().map(|a| column(lines, a, fig)).collect();
        let name = format!(
            "{}{}.png",
            msgs::folder::campaign::CDF_PLOT_PREFIX,
            fig.replace('.', "-")
        );
        if cdf_plot(&out.join(&name), fig, unit_of(fig), &arms, &cols)? {
            writeln!(md, "![{fig}]({name})\n")?;
        }
    }
    let w = &summary["worst_figure"];
    if let (Some(fig), Some(param)) = (w["figure"].as_str(), w["parameter"].as_str()) {
        let x = param_columns(lines, meta)
            .into_iter()
            .find(|(n, _)| n == param)
            .map(|(_, c)| c)
            .unwrap_or_default();
        let series: Vec<(String, Vec<f64>)> = arms
            .iter()
            .map(|a| (a.clone(), column(lines, a, fig)))
            .collect();
        writeln!(
            md,
            "## Worst figure\n\n`{fig}` of `{}` (worst ratio against `{}`: {}) is explained best by \
             `{param}` (Spearman {}).\n",
            w["arm"].as_str().unwrap_or(""),
            arms.first().map_or("", |a| a.as_str()),
            f(&w["worst_ratio"]),
            f(&w["spearman"])
        )?;
        let scatter = msgs::folder::campaign::WORST_SCATTER_PLOT;
        if scatter_plot(
            &out.join(scatter),
            (fig, unit_of(fig)),
            (param, param_unit(param)),
            &x,
            &series,
        )? {
            writeln!(md, "![worst figure]({scatter})\n")?;
        }
    }
    worst_samples_section(&mut md, summary, &arms)?;
    Ok(md)
}

/// report.md's figures per arm (p50, p95, p99, max of each main figure) and its failures.
fn figures_section(
    md: &mut String,
    summary: &Value,
    arms: &[String],
    samples: usize,
) -> std::fmt::Result {
    writeln!(md, "## Figures per arm (t >= settle time for the errors)\n")?;
    writeln!(
        md,
        "| arm | figure | p50 | p95 | p99 | max |\n|---|---|---|---|---|---|"
    )?;
    for arm in arms {
        for fig in MAIN_FIGURES.iter().chain(["clipped_commands"].iter()) {
            let s = &summary["arms"][arm]["figures"][*fig];
            writeln!(
                md,
                "| {arm} | {fig} | {} | {} | {} | {} |",
                f(&s["p50"]),
                f(&s["p95"]),
                f(&s["p99"]),
                f(&s["max"])
            )?;
        }
    }
    writeln!(
        md,
        "\nFailures (a `[pass]` criterion or a termination limit crossed):"
    )?;
    for arm in arms {
        writeln!(
            md,
            "- `{arm}`: {} of {}",
            summary["arms"][arm]["failures"], samples
        )?;
    }
    Ok(())
}

/// report.md's paired comparison of each later arm with the first, sample by sample.
fn paired_section(
    md: &mut String,
    summary: &Value,
    arms: &[String],
    samples: usize,
) -> std::fmt::Result {
    if arms.len() > 1 {
        writeln!(md, "\n## Paired comparison\n")?;
        writeln!(md, "| arms | figure | better | worse | worst ratio | at sample |\n|---|---|---|---|---|---|")?;
        for arm in &arms[1..] {
            let key = format!("{arm} vs {}", arms[0]);
            for fig in MAIN_FIGURES {
                let p = &summary["paired"][&key]["figures"][fig];
                writeln!(
                    md,
                    "| {key} | {fig} | {} | {} | {} | {} |",
                    p["better"],
                    p["worse"],
                    f(&p["worst_ratio"]),
                    p["worst_index"]
                )?;
            }
        }
    }
    for arm in arms.iter().skip(1) {
        let key = format!("{arm} vs {}", arms[0]);
        writeln!(
            md,
            "\n`{arm}` is worse than `{}` on at least one main figure in {} of {} samples.",
            arms[0], summary["paired"][&key]["worse_on_any_main_figure"], samples
        )?;
    }
    Ok(())
}

/// report.md's five worst samples by position error per arm, each with its replay command.
fn worst_samples_section(md: &mut String, summary: &Value, arms: &[String]) -> std::fmt::Result {
    writeln!(md, "## Worst samples by position error\n")?;
    for arm in arms {
        writeln!(md, "`{arm}`:\n")?;
        for e in summary["worst"][arm]
            .as_array()
            .into_iter()
            .flatten()
            .take(5)
        {
            writeln!(
                md,
                "- sample {}: {} m{}: `{}`",
                e["index"],
                f(&e[super::summary::RANK_FIGURE]),
                if e["failed"].as_bool() == Some(true) {
                    " (failed)"
                } else {
                    ""
                },
                e["replay"].as_str().unwrap_or("")
            )?;
        }
        writeln!(md)?;
    }
    Ok(())
}

/// report.md's Pareto sections: the table, the dominance verdict and `pareto.png`, then the
/// share no worse than the first arm (`pareto-share.png`).
fn pareto_section(
    md: &mut String,
    out: &Path,
    summary: &Value,
    arms: &[String],
    samples: usize,
) -> Result<(), DynErr> {
    let p = &summary["pareto"];
    let [xf, yf] = PARETO_FIGURES;
    writeln!(
        md,
        "\n## Pareto: median position error against median ISV\n\nOne point per arm at its \
         medians over the samples, whiskers from p5 to p95 on both axes. {}.\n",
        p["rule"].as_str().unwrap_or("")
    )?;
    writeln!(
        md,
        "| arm | position error p50 [m] | p5-p95 | ISV p50 [m^2/s^3] | p5-p95 | dominated by |\n\
         |---|---|---|---|---|---|"
    )?;
    let band = |a: &str, fig: &str| {
        let b = &p["arms"][a][fig];
        [&b["p5"], &b["p50"], &b["p95"]].map(|v| v.as_f64().unwrap_or(f64::NAN))
    };
    let names = |v: &Value| -> Vec<String> {
        v.as_array()
            .into_iter()
            .flatten()
            .filter_map(|x| x.as_str().map(|s| format!("`{s}`")))
            .collect()
    };
    let mut points = Vec::new();
    for arm in arms {
        let (x, y) = (band(arm, xf), band(arm, yf));
        let by = names(&p["arms"][arm]["dominated_by"]);
        writeln!(
            md,
            "| {arm} | {:.4e} | {:.3e} .. {:.3e} | {:.4} | {:.4} .. {:.4} | {} |",
            x[1],
            x[0],
            x[2],
            y[1],
            y[0],
            y[2],
            if by.is_empty() {
                "-".to_string()
            } else {
                by.join(", ")
            }
        )?;
        points.push(ParetoPoint {
            name: arm.clone(),
            x,
            y,
            dominated: !by.is_empty(),
        });
    }
    writeln!(md)?;
    for arm in arms {
        let by = names(&p["arms"][arm]["dominated_by"]);
        if by.is_empty() {
            writeln!(md, "- `{arm}` is not dominated.")?;
        } else {
            writeln!(md, "- `{arm}` is dominated by {}.", by.join(", "))?;
        }
    }
    if pareto_plot(
        &out.join(msgs::folder::campaign::PARETO_PLOT),
        "Arms: median position error against median ISV",
        ("median position error, t >= settle", unit_of(xf)),
        ("median ISV (Eq. 63)", unit_of(yf)),
        &points,
    )? {
        writeln!(md, "\n![Pareto]({})", msgs::folder::campaign::PARETO_PLOT)?;
    }
    share_section(md, out, summary, arms, samples)
}

/// Each arm's share of samples no worse than the first arm on every main figure (the first
/// arm's own share is 1), from summary.json's paired comparison.
fn share_no_worse(summary: &Value, arms: &[String], arm: &str, samples: usize) -> f64 {
    if arm == arms[0] || samples == 0 {
        return 1.0;
    }
    let key = format!("{arm} vs {}", arms[0]);
    summary["paired"][&key]["worse_on_any_main_figure"]
        .as_u64()
        .map_or(f64::NAN, |w| 1.0 - w as f64 / samples as f64)
}

/// report.md's second Pareto section: the median position error against the share of samples
/// no worse than the first arm on all the main figures (`pareto-share.png`), with the arms
/// that beat each on both (lower or equal median, higher or equal share, one strictly).
fn share_section(
    md: &mut String,
    out: &Path,
    summary: &Value,
    arms: &[String],
    samples: usize,
) -> Result<(), DynErr> {
    let [xf, _] = PARETO_FIGURES;
    let first = &arms[0];
    let points: Vec<(String, f64, f64)> = arms
        .iter()
        .map(|a| {
            let x = summary["pareto"]["arms"][a][xf]["p50"]
                .as_f64()
                .unwrap_or(f64::NAN);
            (a.clone(), x, share_no_worse(summary, arms, a, samples))
        })
        .collect();
    let beaten_by = |i: usize| -> Vec<String> {
        let (_, x, y) = &points[i];
        points
            .iter()
            .enumerate()
            .filter(|&(j, (_, bx, by))| j != i && bx <= x && by >= y && (bx < x || by > y))
            .map(|(_, (n, _, _))| format!("`{n}`"))
            .collect()
    };
    writeln!(
        md,
        "\n## Pareto: median position error against the share no worse than `{first}`\n\n\
         One point per arm: its median position error over the samples and the share of samples \
         in which it is no worse than `{first}` on all {} main figures ({}). An arm is beaten \
         when another has a median no higher and a share no lower, one of them strictly.\n",
        MAIN_FIGURES.len(),
        MAIN_FIGURES.map(|f| format!("`{f}`")).join(", ")
    )?;
    writeln!(
        md,
        "| arm | position error p50 [m] | no worse than `{first}` | beaten by |\n|---|---|---|---|"
    )?;
    let mut plotted = Vec::new();
    for (i, (a, x, y)) in points.iter().enumerate() {
        let by = beaten_by(i);
        writeln!(
            md,
            "| {a} | {x:.4e} | {:.1} % | {} |",
            100.0 * y,
            if by.is_empty() {
                "-".to_string()
            } else {
                by.join(", ")
            }
        )?;
        plotted.push(ParetoPoint {
            name: a.clone(),
            x: [f64::NAN, *x, f64::NAN],
            y: [f64::NAN, *y, f64::NAN],
            dominated: !by.is_empty(),
        });
    }
    if pareto_plot(
        &out.join(msgs::folder::campaign::PARETO_SHARE_PLOT),
        &format!("Arms: median position error against the share no worse than {first}"),
        ("median position error, t >= settle", unit_of(xf)),
        (
            &format!("share of samples no worse than {first} on all main figures"),
            "-",
        ),
        &plotted,
    )? {
        writeln!(
            md,
            "\n![Pareto, share]({})",
            msgs::folder::campaign::PARETO_SHARE_PLOT
        )?;
    }
    Ok(())
}

/// The fault detector's false alarms per arm and, when the samples fly faults, the figures per
/// fault kind: PD and the other arms side by side.
fn faults_section(
    md: &mut String,
    summary: &Value,
    arms: &[String],
    samples: usize,
) -> std::fmt::Result {
    let fs = &summary["faults"];
    writeln!(
        md,
        "\nFault detector false alarms (a level found failing where no fault was active):"
    )?;
    for arm in arms {
        writeln!(md, "- `{arm}`: {} of {samples}", fs["false_alarms"][arm])?;
    }
    let Some(kinds) = fs["kinds"].as_object().filter(|k| !k.is_empty()) else {
        return Ok(());
    };
    writeln!(md, "\n## Faults\n")?;
    writeln!(
        md,
        "Per fault kind: in how many samples the fault was detected on its level, the delay from \
         the fault to the detection, the samples that crossed a termination limit (Eqs. 20-21), \
         and those that crossed one where `{}` did not; then how each sample ended: completed \
         (the deployment reached its planned length), held (a jammed reel: the formation safe \
         and stopped short, judged against the held reference) or lost (a termination limit \
         crossed).\n",
        arms[0]
    )?;
    writeln!(
        md,
        "| kind | samples | arm | detected | delay p50 [s] | delay max [s] | terminated | \
         terminated where `{}` did not | false alarms | completed | held | lost |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|",
        arms[0]
    )?;
    for (kind, k) in kinds {
        for arm in arms {
            let a = &k["arms"][arm];
            let rate = a["detection_rate"]
                .as_f64()
                .map_or("-".to_string(), |r| format!("{:.1} %", 100.0 * r));
            writeln!(
                md,
                "| {kind} | {} | {arm} | {} ({rate}) | {} | {} | {} | {} | {} | {} | {} | {} |",
                k["samples"],
                a["detected"],
                f(&a["delay_p50"]),
                f(&a["delay_max"]),
                a["terminated"],
                a["terminated_where_first_did_not"],
                a["false_alarms"],
                a["completed"],
                a["held"],
                a["lost"]
            )?;
        }
    }
    writeln!(
        md,
        "\nThe same outcomes split by what physics allows (docs/model.md, \"What a fault leaves \
         inside the limits\"): each sample's fault inside or beyond its bound (the line's \
         `fault_bound`), completed / held / lost.\n"
    )?;
    writeln!(
        md,
        "| kind | arm | inside | completed / held / lost inside | beyond | \
         completed / held / lost beyond |\n|---|---|---|---|---|---|"
    )?;
    for (kind, k) in kinds {
        for arm in arms {
            let a = &k["arms"][arm];
            let part = |w: &str| {
                let p = &a[w];
                format!("{} / {} / {}", p["completed"], p["held"], p["lost"])
            };
            writeln!(
                md,
                "| {kind} | {arm} | {} | {} | {} | {} |",
                a["inside"]["samples"],
                part("inside"),
                a["beyond"]["samples"],
                part("beyond")
            )?;
        }
    }
    Ok(())
}
