//! `campaign replay`: one sample of a campaign flown again by every arm, with the files that
//! let `plant-sim simulate` fly it once more.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use msgs::folder::{campaign as files, run};

use super::arm::Arm;
use super::{fly, io_err, line_of, spec, CampaignError, Spec};

/// What `campaign replay` wrote for one arm.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub arm: String,
    pub dir: PathBuf,
    pub outcome: fly::Outcome,
}

/// Replays sample `index` into `out`: `scenario.toml` (the sample's scenario), `sample.json`
/// (its line of `samples.jsonl`) and, per arm, `ARM/scenario.toml` (the same with the arm's
/// `[policies]`, so `plant-sim simulate --scenario ARM/scenario.toml` flies it again),
/// `ARM/trace.csv` and `ARM/report.json`.
pub fn replay(spec: &Spec, index: u64, out: &Path) -> Result<Vec<Replayed>, CampaignError> {
    if index >= spec.samples {
        return Err(CampaignError::Shard(format!(
            "--index {index} is not a sample of this campaign (0..{})",
            spec.samples
        )));
    }
    let s = spec.sample(index)?;
    std::fs::create_dir_all(out).map_err(io_err(format!("cannot create {}", out.display())))?;
    let write = |p: PathBuf, bytes: &[u8]| {
        std::fs::write(&p, bytes).map_err(io_err(format!("cannot write {}", p.display())))
    };
    write(out.join(files::SCENARIO), s.toml.as_bytes())?;
    let mut done = Vec::new();
    let mut arms = BTreeMap::new();
    for arm in &spec.arms {
        let dir = out.join(&arm.name);
        std::fs::create_dir_all(&dir)
            .map_err(io_err(format!("cannot create {}", dir.display())))?;
        let text = match arm.estimator {
            Some(on) => spec::with_estimator(&s.toml, on).map_err(|e| CampaignError::Io {
                what: "the sample's scenario".into(),
                error: e,
            })?,
            None => s.toml.clone(),
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| CampaignError::Io {
            what: "the sample's scenario".into(),
            error: e.to_string(),
        })?;
        table.insert("policies".into(), toml::Value::Table(policies_table(arm)));
        write(
            dir.join(files::SCENARIO),
            toml::to_string(&table).unwrap_or_default().as_bytes(),
        )?;
        let tp = dir.join(run::TRACE);
        let file = std::fs::File::create(&tp)
            .map_err(io_err(format!("cannot create {}", tp.display())))?;
        let scenario = s.scenario_for(arm);
        let mp = dir.join(run::MCAP);
        let log = plant_sim::closed_loop::runlog::RunLog::new(scenario, false)
            .with_mcap_file(&mp)
            .map_err(io_err(format!("cannot create {}", mp.display())))?;
        let (outcome, _) = fly::fly_logged(arm, scenario, Some(file), Some(log)).map_err(
            io_err(format!("cannot write {} or {}", tp.display(), mp.display())),
        )?;
        let j = outcome.to_json();
        write(
            dir.join(run::FIGURES),
            (serde_json::to_string_pretty(&j).unwrap_or_default() + "\n").as_bytes(),
        )?;
        arms.insert(arm.name.clone(), j);
        done.push(Replayed {
            arm: arm.name.clone(),
            dir,
            outcome,
        });
    }
    let line = line_of(&s, arms);
    write(out.join(files::SAMPLE), (line + "\n").as_bytes())?;
    Ok(done)
}

/// The `[policies]` table that flies `arm` in `plant-sim simulate`: each level's policy file
/// (or "none") and the arm's laws.
fn policies_table(arm: &Arm) -> toml::Table {
    let slot = |p: &Option<plant_sim::closed_loop::policies::StartPolicy>| {
        toml::Value::String(p.as_ref().map_or("none".into(), |p| {
            p.file
                .canonicalize()
                .unwrap_or(p.file.clone())
                .display()
                .to_string()
        }))
    };
    let mut pol = toml::Table::new();
    pol.insert("tether".into(), slot(&arm.plan.tether));
    pol.insert("satellite".into(), slot(&arm.plan.satellite));
    if let Some(g) = arm.plan.fixed_gain {
        let mut t = toml::Table::new();
        t.insert("kp".into(), toml::Value::Float(g.kp));
        t.insert("kd".into(), toml::Value::Float(g.kd));
        pol.insert("fixed_gain".into(), toml::Value::Table(t));
    }
    if let Some(r) = arm.plan.reel_law {
        let mut t = toml::Table::new();
        t.insert("kp".into(), toml::Value::Float(r.kp));
        t.insert("kd".into(), toml::Value::Float(r.kd));
        t.insert("feed_forward".into(), toml::Value::Boolean(r.feed_forward));
        pol.insert("reel_law".into(), toml::Value::Table(t));
    }
    if let Some(l) = arm.plan.satellite_law {
        pol.insert(l.key().into(), l.to_toml());
    }
    if let Some(b) = arm.plan.satellite_base {
        pol.insert(
            plant_sim::closed_loop::control::SatelliteBase::KEY.into(),
            b.to_toml(),
        );
    }
    pol
}
