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
