//! A run's curves: one row per episode (`curves.csv`) and per deterministic evaluation
//! (`evals.csv`), and the selection of the kept policy among the evaluations.
use std::path::Path;

use msgs::folder::train as files;
use serde::{Deserialize, Serialize};

use crate::config::Selection;
use crate::error::{io, read_text, RunError};

/// One finished episode, a row of `curves.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    pub episode: u64,
    /// Environment steps taken when the episode ended.
    pub total_steps: u64,
    /// Sum of the paper's rewards.
    pub reward: f64,
    pub length: u64,
    /// Start time on the reference [s].
    pub t0: f64,
    pub terminated: bool,
}

/// One deterministic evaluation on the full scenario, a row of `evals.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    pub total_steps: u64,
    /// Sum of the paper's rewards over the full scenario from the reference at t = 0.
    pub reward: f64,
    /// Steps survived (= scenario steps when never terminated).
    pub length: u64,
    /// Largest ||l - l_d|| (tether) or ||r - r^d|| (satellite) for t >= settle_time [m].
    pub ss_error: f64,
    /// Largest component |l_j - l_d| (tether) or |r_k - r^d_k| (satellite) for
    /// t >= settle_time [m]: the figure `trainer eval` reports (infinite after a failure).
    #[serde(default)]
    pub ss_max_abs: f64,
    /// Integral of the squared total thrust over the run (Eq. 63) [m^2/s^3].
    #[serde(default)]
    pub isv: f64,
}

impl EvalRow {
    /// One number that orders evaluations by survival first, then reward (rewards are
    /// bounded by a few per step, so 1e6 per step survived dominates).
    pub fn score(&self) -> f64 {
        self.length as f64 * 1e6 + self.reward
    }

    /// The reported error, capped at 1e3 m (errors are well under that when the run
    /// survives: the limits are 1-2 m); a failed run's infinite error is the cap.
    fn capped_error(&self) -> f64 {
        if self.ss_max_abs.is_finite() {
            self.ss_max_abs.min(1e3)
        } else {
            1e3
        }
    }

    /// The order of `selection`: larger is better. `first` is the run's first evaluation
    /// and `tolerance` the config's `selection_tolerance` (both used by `reward-no-worse`).
    pub fn score_by(&self, selection: Selection, first: &EvalRow, tolerance: f64) -> f64 {
        match selection {
            Selection::SurvivalReward => self.score(),
            Selection::SurvivalError => self.length as f64 * 1e6 - self.capped_error() * 1e3,
            // Rewards over a whole evaluation are above -2e5 (at most ~16 per step, 1e4
            // steps), so the offset of 1e6 puts every eligible one above every other, and
            // 1e7 per step survived above both.
            Selection::RewardNoWorse => {
                let survival = self.length as f64 * 1e7;
                if self.capped_error() <= first.capped_error() * (1.0 + tolerance) {
                    survival + 1e6 + self.reward.max(-9e5)
                } else {
                    survival - self.capped_error() * 1e3
                }
            }
            // Ratios to a surviving first evaluation are finite and positive; 1e6 per step
            // survived dominates them. A failed run's infinite figures are capped.
            Selection::Front => {
                let ratio = |v: f64, v0: f64| {
                    if v.is_finite() && v0 > 0.0 && v0.is_finite() {
                        (v / v0).min(1e3)
                    } else {
                        1e3
                    }
                };
                let worst = ratio(self.capped_error(), first.capped_error())
                    .max(ratio(self.isv, first.isv));
                self.length as f64 * 1e6 - worst
            }
        }
    }

    /// The evaluation `selection` keeps among `rows` (the first row is the reference of
    /// `reward-no-worse`).
    pub fn best_of(rows: &[EvalRow], selection: Selection, tolerance: f64) -> Option<&EvalRow> {
        let first = rows.first()?;
        rows.iter().max_by(|a, b| {
            a.score_by(selection, first, tolerance)
                .total_cmp(&b.score_by(selection, first, tolerance))
        })
    }
}

pub(crate) fn write_csvs(
    out: &Path,
    curves: &[EpisodeRow],
    evals: &[EvalRow],
) -> Result<(), RunError> {
    let p = out.join(files::CURVES);
    let mut s = String::from("episode,total_steps,reward,length,t0,terminated\n");
    for r in curves {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.episode, r.total_steps, r.reward, r.length, r.t0, r.terminated as u8
        ));
    }
    io(&p, msgs::file::write_atomic(&p, s.as_bytes()))?;
    let p = out.join(files::EVALS);
    let mut s = String::from("total_steps,reward,length,ss_error,ss_max_abs,isv\n");
    for r in evals {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.total_steps, r.reward, r.length, r.ss_error, r.ss_max_abs, r.isv
        ));
    }
    io(&p, msgs::file::write_atomic(&p, s.as_bytes()))
}

/// Reads a run's `curves.csv`.
pub fn read_curves(path: &Path) -> Result<Vec<EpisodeRow>, RunError> {
    let text = io(path, read_text(path, msgs::file::MAX_RECORD_LEN))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || {
            RunError::Config(format!(
                "{}:{}: not a curves.csv row: {line}",
                path.display(),
                i + 1
            ))
        };
        if f.len() != 6 {
            return Err(bad());
        }
        rows.push(EpisodeRow {
            episode: f[0].parse().map_err(|_| bad())?,
            total_steps: f[1].parse().map_err(|_| bad())?,
            reward: f[2].parse().map_err(|_| bad())?,
            length: f[3].parse().map_err(|_| bad())?,
            t0: f[4].parse().map_err(|_| bad())?,
            terminated: f[5] == "1",
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(length: u64, reward: f64, err: f64) -> EvalRow {
        EvalRow {
            total_steps: 0,
            reward,
            length,
            ss_error: err,
            ss_max_abs: err,
            isv: 0.0,
        }
    }

    /// The kept policy survives longest; among survivors, `survival-error` keeps the smallest
    /// reported error even at a lower reward, `survival-reward` the highest reward.
    #[test]
    fn selection_puts_survival_first_then_the_chosen_figure() {
        let (low_err, high_reward, died) = (
            row(10_000, -9000.0, 0.03),
            row(10_000, -4000.0, 0.12),
            row(9_000, -100.0, f64::INFINITY),
        );
        let best =
            |sel: Selection| *EvalRow::best_of(&[low_err, high_reward, died], sel, 0.05).unwrap();
        assert_eq!(best(Selection::SurvivalError), low_err);
        assert_eq!(best(Selection::SurvivalReward), high_reward);
    }

    /// `reward-no-worse` keeps the highest reward among survivors whose error is within the
    /// tolerance of the first evaluation's (the baseline's), and never a policy that left the
    /// limit, whatever its reward.
    #[test]
    fn reward_no_worse_keeps_the_best_reward_within_the_baselines_error() {
        let baseline = row(10_000, -9000.0, 0.064);
        let slightly_worse = row(10_000, -5000.0, 0.066); // within 5 %
        let better_reward_worse_error = row(10_000, -4000.0, 0.10);
        let died = row(9_000, -100.0, f64::INFINITY);
        let rows = [baseline, better_reward_worse_error, slightly_worse, died];
        let sel = Selection::RewardNoWorse;
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.05).unwrap(), slightly_worse);
        // With no tolerance only the baseline itself qualifies.
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.0).unwrap(), baseline);
        // When nothing else qualifies the smallest error wins, and survival comes first.
        let rows = [baseline, better_reward_worse_error, died];
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.05).unwrap(), baseline);
        let rows = [
            row(9_000, -9000.0, f64::INFINITY),
            died,
            row(10_000, -9e4, 0.5),
        ];
        assert_eq!(EvalRow::best_of(&rows, sel, 0.05).unwrap().length, 10_000);
    }

    /// `front` keeps the evaluation that beats the first on both position error and ISV by
    /// the largest common factor, whatever the rewards; an evaluation better on one figure and
    /// worse on the other by more loses to the first; survival still comes first.
    #[test]
    fn front_selection_ranks_on_position_error_and_isv_not_reward() {
        let fig = |length: u64, reward: f64, err: f64, isv: f64| EvalRow {
            isv,
            ..row(length, reward, err)
        };
        let start = fig(10_000, -5000.0, 0.004, 3.15);
        let both = fig(10_000, -6000.0, 0.0036, 3.10); // 0.9x error, 0.987x ISV
        let best_reward = fig(10_000, -3000.0, 0.0030, 3.30); // stiffer: dearer ISV
        let more_on_both = fig(10_000, -7000.0, 0.0038, 3.12); // 0.95x, 0.994x
        let died = fig(9_000, -100.0, f64::INFINITY, f64::INFINITY);
        let sel = Selection::Front;
        let rows = [start, best_reward, more_on_both, both, died];
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.0).unwrap(), both);
        // Nothing better on both: the first evaluation stays.
        let rows = [start, best_reward, died];
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.0).unwrap(), start);
        // The survivor wins over every failed run.
        let rows = [died, fig(10_000, -9e4, 0.5, 40.0)];
        assert_eq!(EvalRow::best_of(&rows, sel, 0.0).unwrap().length, 10_000);
    }
}
