//! Training across dispersions (`--dispersion SPEC`): each episode flies a plant, an initial
//! deviation, sensor noise and actuator limits drawn from a campaign spec, with the drawing
//! code of `plant-sim campaign` ([`campaign::Spec::sample`]), never a copy.
//!
//! The draws are deterministic from the run's seed: each episode's sample index comes from the
//! run's RNG (whose position a checkpoint stores), so a resumed run draws what an
//! uninterrupted one would. The sample streams are seeded with [`training_seed`] and
//! [`evaluation_seed`], which always set bit 63; a campaign spec's seed is a TOML integer
//! that `plant-sim campaign` takes only when it is not negative, so below 2^63: no campaign
//! spec, the evaluation's or any other, has a training stream's seed. (A draw of a training
//! sample and one of a campaign's sample coincide only if their 64-bit per-key stream seeds
//! do, about 2^-64 per pair.)
use std::path::Path;

use campaign::{CampaignError, Spec};
use plant_sim::closed_loop::scenario::Scenario;

use crate::error::RunError;
use crate::rng::Rng;

/// The dispersed keys a training episode applies: the plant and its disturbances, the initial
/// state, the sensors, the actuators and the navigation filter's settings (the flight
/// computer's nominal model stays the base's: `Spec::sample` pins it). The reference (`plant.a`,
/// `plant.l0`, `plant.omega0`), the PD gains, the time grid and the SIL settings are the
/// base's: the observation bounds, the action ranges and the controller are built from them.
pub const APPLIED: [&str; 7] = [
    "plant.",
    "disturbances.",
    "model.",
    "initial.",
    "sensors.",
    "actuators.",
    "estimator.",
];

/// `[plant]` keys that set the reference the agent tracks, which stays the base's.
const REFERENCE_KEYS: [&str; 3] = ["plant.a", "plant.l0", "plant.omega0"];

/// SplitMix64 finaliser.
fn mix(mut z: u64) -> u64 {
    for _ in 0..2 {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
    }
    z
}

/// The seed of the training episodes' sample stream for a spec of seed `spec_seed`: bit 63
/// set, so it is never a campaign spec's seed.
pub fn training_seed(spec_seed: u64) -> u64 {
    mix(spec_seed ^ 0x7472_6169_6e69_6e67) | 1 << 63 // "training"
}

/// The seed of the stream of the training-time evaluation's samples: bit 63 set, and another
/// stream than the episodes'.
pub fn evaluation_seed(spec_seed: u64) -> u64 {
    mix(spec_seed ^ 0x6576_616c_7561_7465) | 1 << 63 // "evaluate"
}

/// A loaded dispersion spec, with its two sample streams.
#[derive(Debug, Clone)]
pub struct Dispersion {
    /// The spec as loaded (its own seed, for messages and provenance).
    pub spec: Spec,
    episodes: Spec,
    evaluations: Spec,
    /// Samples each training-time evaluation flies.
    pub evaluation_samples: u64,
    /// The navigation filter on (`true`) or off (`false`) in every episode and evaluation
    /// sample, with the base scenario's `[estimator]` settings; `None`: as each sample says.
    pub estimator: Option<bool>,
}

fn refused(path: &Path, e: CampaignError) -> RunError {
    RunError::Config(format!(
        "--dispersion {}: {e}; nothing was written",
        path.display()
    ))
}

impl Dispersion {
    /// Reads and checks the spec at `path` (as `plant-sim campaign` does, arms aside) and
    /// refuses a dispersed key a training episode cannot apply, naming it and its
    /// distribution. The first episodes' and every evaluation sample are drawn once here, so
    /// a distribution that draws a refused scenario is reported before anything is written.
    pub fn load(
        path: &Path,
        evaluation_samples: u64,
        estimator: Option<bool>,
    ) -> Result<Dispersion, RunError> {
        let spec = Spec::load_dispersion(path).map_err(|e| refused(path, e))?;
        for (key, dist) in &spec.dispersion {
            let reason = if REFERENCE_KEYS.contains(&key.as_str()) {
                Some("sets the reference the agent tracks, whose observation bounds and action ranges are the base scenario's")
            } else if !APPLIED.iter().any(|p| key.starts_with(p)) {
                Some("is not a key a training episode applies: the PD gains, the time grid, the controller and the run settings are the base scenario's")
            } else {
                None
            };
            if let Some(why) = reason {
                return Err(RunError::Config(format!(
                    "--dispersion {}: key `dispersion.\"{key}\"` = {} {why}; the trainer applies \
                     the keys under {} (except {}); remove the key or put it in the base \
                     scenario; nothing was written",
                    path.display(),
                    dist.shown(),
                    APPLIED.join(", "),
                    REFERENCE_KEYS.join(", "),
                )));
            }
        }
        if !(1..=100).contains(&evaluation_samples) {
            return Err(RunError::Config(format!(
                "`dispersion.evaluation_samples` = {evaluation_samples} must be in 1..=100 \
                 (samples each training-time evaluation flies)"
            )));
        }
        let mut episodes = spec.clone();
        episodes.seed = training_seed(spec.seed);
        let mut evaluations = spec.clone();
        evaluations.seed = evaluation_seed(spec.seed);
        let d = Dispersion {
            spec,
            episodes,
            evaluations,
            evaluation_samples,
            estimator,
        };
        for i in 0..64 {
            d.drawn(&d.episodes, i).map_err(|e| refused(path, e))?;
        }
        for i in 0..evaluation_samples {
            d.evaluation(i).map_err(|e| refused(path, e))?;
        }
        Ok(d)
    }

    /// The base scenario: the environment's reference, observation bounds and controller.
    pub fn base(&self) -> Result<Scenario, RunError> {
        Scenario::load(&self.spec.base_path).map_err(|e| RunError::Config(e.to_string()))
    }

    /// The scenario of the next training episode: the sample whose index the run's RNG draws.
    pub fn episode(&self, rng: &mut Rng) -> Result<Scenario, CampaignError> {
        let index = rng.next_u64();
        self.drawn(&self.episodes, index)
    }

    /// The scenario of evaluation sample `i` (the same for every evaluation of a run and for
    /// every run on this spec).
    pub fn evaluation(&self, i: u64) -> Result<Scenario, CampaignError> {
        self.drawn(&self.evaluations, i)
    }

    /// Sample `index` of `stream`, with the filter switched as [`Dispersion::estimator`] says
    /// (the same draws either way: the switch is laid over the drawn scenario).
    fn drawn(&self, stream: &Spec, index: u64) -> Result<Scenario, CampaignError> {
        let sample = stream.sample(index)?;
        match self.estimator {
            Some(on) if on != sample.scenario.estimator.is_some() => {
                stream.with_filter(index, &sample.toml, on)
            }
            _ => Ok(sample.scenario),
        }
    }
}
