//! What a run flies: the scenario and the policies the controller starts with.
use std::path::{Path, PathBuf};

pub use plant_sim::closed_loop::policies::{
    default_policy, default_policy_candidates, shown, PolicyArgs, PolicyPlan, StartPolicy,
};
use plant_sim::closed_loop::scenario::Scenario;

use super::{LaunchError, RunArgs};

/// The scenario `sil run` uses with no `--scenario`: the shipped `scenarios/deployment.toml`
/// found from the source tree this binary was built from or from the binary's place in
/// `target/<profile>/`, else the identical built-in default.
pub fn default_scenario() -> Option<PathBuf> {
    let mut candidates =
        vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/deployment.toml")];
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            candidates.push(dir.join("../../scenarios/deployment.toml"));
        }
    }
    candidates.into_iter().find(|p| p.is_file())
}

/// The policies a run starts with, planned as `plant-sim simulate` plans them
/// ([`plant_sim::closed_loop::policies::plan_policies`]).
pub fn plan_policies(args: &RunArgs, scenario: &Scenario) -> Result<PolicyPlan, LaunchError> {
    Ok(plant_sim::closed_loop::policies::plan_policies(
        &args.policy_args(),
        scenario,
    )?)
}

/// The key a run's controller trusts (`[policies] trust`), as summary.json and the report
/// name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrustPlan {
    pub file: PathBuf,
    pub key_id: String,
}

/// Reads the scenario's `[policies] trust` key and checks, before anything starts, that each
/// start policy is signed by it for its own slot (the controller would refuse it at start).
/// `None` without a trust key: policies fly unsigned, as the report says.
pub fn check_trust(
    scenario: &Scenario,
    plan: &PolicyPlan,
) -> Result<Option<TrustPlan>, LaunchError> {
    let Some(file) = &scenario.policies.trust else {
        return Ok(None);
    };
    let trust = controller::keys::Trust::from_file(file).map_err(LaunchError::Trust)?;
    for p in [&plan.tether, &plan.satellite].into_iter().flatten() {
        let refused = |why: String| {
            LaunchError::Trust(format!(
                "the {} start policy {} is refused: {why}",
                p.role,
                shown(&p.file)
            ))
        };
        let bytes = controller::policy_cli::read_policy_file(&p.file)
            .map_err(|e| refused(e.to_string()))?;
        let view = msgs::policy::decode_for(&bytes, p.role).map_err(|e| refused(e.to_string()))?;
        trust
            .check_signature(&view)
            .map_err(|e| refused(e.to_string()))?;
    }
    Ok(Some(TrustPlan {
        file: file.clone(),
        key_id: trust.key_id().to_string(),
    }))
}
