//! The training curves' PNGs (the paper's Figs. 9-11), drawn by the `plots` crate.
use std::path::Path;

use crate::curves::EpisodeRow;
use plots::lines::lines;

type PlotResult = Result<(), Box<dyn std::error::Error>>;

/// A moving average over `w` points (trailing), for readable training curves.
pub fn smooth(ys: &[f64], w: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(ys.len());
    let mut sum = 0.0;
    for i in 0..ys.len() {
        sum += ys[i];
        if i >= w {
            sum -= ys[i - w];
        }
        out.push(sum / (i + 1).min(w) as f64);
    }
    out
}

/// The paper's Figs. 9-10: episode reward and episode length per episode (raw and smoothed),
/// written as `<path>` (reward) and `<stem>_length.png`.
pub fn curves_png(path: &Path, level: &str, rows: &[EpisodeRow]) -> PlotResult {
    curves_compare_png(path, level, &[(String::from("main"), rows.to_vec())])
}

/// Training curves of several runs on shared axes (main run and ablations, Fig. 11).
pub fn curves_compare_png(
    path: &Path,
    level: &str,
    runs: &[(String, Vec<EpisodeRow>)],
) -> PlotResult {
    let mut reward = Vec::new();
    let mut length = Vec::new();
    for (i, (name, rows)) in runs.iter().enumerate() {
        let w = (rows.len() / 50).clamp(1, 100);
        let r: Vec<f64> = rows.iter().map(|r| r.reward).collect();
        let l: Vec<f64> = rows.iter().map(|r| r.length as f64).collect();
        let x: Vec<f64> = rows.iter().map(|r| r.episode as f64).collect();
        let c = plots::color(i);
        reward.push((
            format!("{name} (moving mean of {w})"),
            x.iter().copied().zip(smooth(&r, w)).collect(),
            c,
        ));
        length.push((
            format!("{name} (moving mean of {w})"),
            x.iter().copied().zip(smooth(&l, w)).collect(),
            c,
        ));
    }
    lines(
        path,
        &format!("{level}: episode reward"),
        "episode",
        "episode reward",
        &reward,
    )?;
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("curves");
    let lp = path.with_file_name(format!("{stem}_length.png"));
    lines(
        &lp,
        &format!("{level}: episode length"),
        "episode",
        "steps",
        &length,
    )
}
