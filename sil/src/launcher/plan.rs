//! What a run flies: the scenario and the policies the controller starts with.
use std::path::PathBuf;

pub use plant_sim::closed_loop::policies::{
    checkout_root, default_policy, default_policy_candidates, no_checkout_note, shown, PolicyArgs,
    PolicyPlan, StartPolicy,
};
use plant_sim::closed_loop::scenario::Scenario;

use super::{LaunchError, RunArgs};
pub use crate::run::TrustPlan;

/// The scenario `sil run` uses with no `--scenario`: `scenarios/deployment.toml` of the
/// checkout around the current folder ([`checkout_root`]), else (outside a checkout) the
/// identical built-in default, which [`default_scenario_note`] says.
pub fn default_scenario() -> Option<PathBuf> {
    checkout_root()
        .map(|root| root.join("scenarios/deployment.toml"))
        .filter(|p| p.is_file())
}

/// The line `sil run` prints when it flies the built-in deployment because no checkout is
/// around the current folder.
pub fn default_scenario_note() -> String {
    format!(
        "{}; flying the built-in deployment (the defaults scenarios/deployment.toml writes out)",
        no_checkout_note("scenarios/deployment.toml", "--scenario FILE")
    )
}

/// The policies a run starts with, planned as `plant-sim simulate` plans them
/// ([`plant_sim::closed_loop::policies::plan_policies`]).
pub fn plan_policies(args: &RunArgs, scenario: &Scenario) -> Result<PolicyPlan, LaunchError> {
    Ok(plant_sim::closed_loop::policies::plan_policies(
        &args.policy_args(),
        scenario,
    )?)
}

/// Reads the scenario's `[policies] trust` key and checks, before anything starts, that each
/// start policy is signed by it for its own slot, with a counter not below the key's counter
/// state (the controller would refuse it at start).
/// `None` without a trust key: policies fly unsigned, as the report says.
pub fn check_trust(
    scenario: &Scenario,
    plan: &PolicyPlan,
) -> Result<Option<TrustPlan>, LaunchError> {
    let Some(file) = &scenario.policies.trust else {
        return Ok(None);
    };
    let trust =
        controller::keys::Trust::from_file(file).map_err(|e| LaunchError::Trust(e.to_string()))?;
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
        // A new run: its start policies must not be older than the key's counter state.
        trust
            .check_start(&view, false)
            .map_err(|e| refused(e.to_string()))?;
    }
    Ok(Some(TrustPlan {
        file: file.clone(),
        key_id: trust.key_id().to_string(),
    }))
}
