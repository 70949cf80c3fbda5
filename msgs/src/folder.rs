//! The names of the files a run, a campaign and a training leave in their folder: one const per
//! file, which every writer and every reader of it uses (docs/sil.md, docs/campaign-outputs.md
//! and docs/training.md describe what each holds).

/// A flown run's folder: `sil run --out` (the launcher points `plant-sim serve --out`, the
/// controller's swap record and store, the PIL bridge and the gateways at it), and the files
/// `plant-sim simulate --out` and each arm of `campaign replay` share with it.
pub mod run {
    /// Every state of the run, one CSV row per recorded step: written by `plant-sim serve` and
    /// `plant-sim simulate`, checked and drawn by `sil run`.
    pub const TRACE: &str = "trace.csv";
    /// The run's channels for Foxglove and PlotJuggler (MCAP): written by the plant's run log.
    pub const MCAP: &str = "run.mcap";
    /// [`MCAP`] while it is written; renamed to it when the log is whole.
    pub const MCAP_TMP: &str = "run.mcap.tmp";
    /// The run's figures (`plant_sim::closed_loop::report::Report`): written by `plant-sim
    /// simulate`, and by each arm of `campaign replay` (with the sample's verdict).
    pub const FIGURES: &str = "report.json";
    /// The run's verdict and figures (`sil::record::Summary`): written by `sil run`.
    pub const SUMMARY: &str = "summary.json";
    /// The run's latency statistics and the conditions they were measured in: written by
    /// `sil run` from [`TIMING_CSV`].
    pub const TIMING: &str = "timing.json";
    /// The raw timestamps of every step (`plant_sim::closed_loop::timing::TIMING_HEADER`):
    /// written by `plant-sim serve`, read by `sil run`.
    pub const TIMING_CSV: &str = "timing.csv";
    /// The run's report for people (Markdown): written by `sil run`.
    pub const REPORT: &str = "report.md";
    /// Positions against the reference: drawn by `sil run` from [`TRACE`].
    pub const TRACKING_PLOT: &str = "tracking.png";
    /// Tether lengths against the reference: drawn by `sil run` from [`TRACE`].
    pub const TETHERS_PLOT: &str = "tethers.png";
    /// Thrusts and reel commands: drawn by `sil run` from [`TRACE`].
    pub const COMMANDS_PLOT: &str = "commands.png";
    /// The latency histograms: drawn by `sil run` from [`TIMING_CSV`].
    pub const TIMING_PLOT: &str = "timing.png";
    /// What the served plant saw (`plant_sim::closed_loop::record::PlantRecord`): written by
    /// `plant-sim serve`, read by `sil run`.
    pub const PLANT: &str = "plant.json";
    /// The run's iceoryx2 service prefix, one line: written by `sil run`.
    pub const PREFIX: &str = "prefix";
    /// The policy swaps the controller accepted or refused, one tagged JSON line each: appended
    /// by the controller (`controller run --swap-record`), read by `sil run`.
    pub const SWAP_RECORD: &str = "policy-swaps.jsonl";
    /// The folder where the controller keeps each accepted policy (`controller run
    /// --policy-store`), so a restarted controller resumes with what was flying.
    pub const POLICY_STORE: &str = "policy-store";
    /// The plant's standard output and error: written by `sil run`.
    pub const PLANT_LOG: &str = "plant.log";
    /// The controller's (or the PIL bridge's) standard output and error: written by `sil run`.
    pub const CONTROLLER_LOG: &str = "controller.log";
    /// The plant's process id: written by `sil run`.
    pub const PLANT_PID: &str = "plant.pid";
    /// The controller's (or the PIL bridge's) process id: written by `sil run`.
    pub const CONTROLLER_PID: &str = "controller.pid";
    /// What the controller flies (`controller::setup::Setup`, TOML): written by `sil run`, read
    /// by `controller run --setup` and the PIL bridge.
    pub const CONTROLLER_SETUP: &str = "controller-setup.toml";
    /// The processor-in-the-loop run's figures (flash, RAM, stack, instructions per step): written
    /// by `pil-bridge` at exit, read by `sil run`.
    pub const PIL: &str = "pil.json";
    /// QEMU's process id, beside [`PIL`]: written by `pil-bridge`.
    pub const QEMU_PID: &str = "qemu.pid";
    /// The plant-side gateway's standard output and error (a run across hosts): written by
    /// `sil run`.
    pub const GATEWAY_LOG: &str = "gateway.log";
    /// The plant-side gateway's process id: written by `sil run`.
    pub const GATEWAY_PID: &str = "gateway.pid";
    /// The link's figures (`gateway::report::LinkReport`): written by the plant-side gateway,
    /// read by `sil run`.
    pub const LINK: &str = "link.json";
    /// [`LINK`] while it is written; renamed to it when whole.
    pub const LINK_TMP: &str = "link.json.tmp";
    /// One row per link event (`gateway::report::LINK_HEADER`): written by the plant-side
    /// gateway, read by `sil run`.
    pub const LINK_CSV: &str = "link.csv";
    /// The controller host's identity and what it flew (`sil::record::ControllerHost`): written
    /// by `sil run` across hosts.
    pub const CONTROLLER_HOST: &str = "controller-host.json";
}

/// A campaign's folder: `plant-sim campaign run --out`, `campaign merge --out`, `campaign tune
/// --out` and `campaign replay --out`.
pub mod campaign {
    /// One JSON line per sample, by index: written by `campaign run` and `campaign merge`, read
    /// by `merge` and `replay`.
    pub const SAMPLES: &str = "samples.jsonl";
    /// The spec, its hash, the seed, the arms and the shard: written by `campaign run` and
    /// `merge`, read by `merge` and `replay`.
    pub const META: &str = "campaign.json";
    /// Each arm's figures over the samples: written by `campaign run` and `merge`.
    pub const SUMMARY: &str = "summary.json";
    /// The campaign's report for people (Markdown, with the plots below): written by `campaign
    /// run` and `merge`.
    pub const REPORT: &str = "report.md";
    /// The arms on their steady-state error and failure share: drawn into [`REPORT`].
    pub const PARETO_PLOT: &str = "pareto.png";
    /// The same points on the two share axes: drawn into [`REPORT`].
    pub const PARETO_SHARE_PLOT: &str = "pareto-share.png";
    /// The worst figure against its parameter: drawn into [`REPORT`].
    pub const WORST_SCATTER_PLOT: &str = "worst-scatter.png";
    /// Each main figure's CDF per arm is drawn as `cdf-FIGURE.png` (dots in FIGURE as dashes).
    pub const CDF_PLOT_PREFIX: &str = "cdf-";
    /// The tuned gains and every candidate's figures: written by `campaign tune`.
    pub const TUNE: &str = "tune.json";
    /// The tuning's report for people (Markdown): written by `campaign tune`.
    pub const TUNE_REPORT: &str = "tune.md";
    /// The candidate gains and the arms on the Pareto axes: drawn into [`TUNE_REPORT`].
    pub const TUNE_PLOT: &str = "tune-pareto.png";
    /// The replayed sample's scenario, and each arm's (with its `[policies]`) in the arm's
    /// folder: written by `campaign replay`.
    pub const SCENARIO: &str = "scenario.toml";
    /// The replayed sample's line of [`SAMPLES`]: written by `campaign replay`.
    pub const SAMPLE: &str = "sample.json";
}

/// A training's folder (`trainer train --out`), an evaluation's (`trainer eval --out`) and a
/// pipeline's (`trainer pipeline --out`).
pub mod train {
    /// The run's full config (TOML), read back by `--resume`: written by `trainer train`.
    pub const CONFIG: &str = "config.toml";
    /// One row per episode: written by `trainer train`, read by `trainer curves`.
    pub const CURVES: &str = "curves.csv";
    /// One row per periodic evaluation: written by `trainer train`.
    pub const EVALS: &str = "evals.csv";
    /// The learning curve drawn from [`CURVES`]: written by `trainer train`.
    pub const CURVES_PLOT: &str = "curves.png";
    /// The networks, optimisers and progress to resume from: written by `trainer train`.
    pub const CHECKPOINT: &str = "checkpoint.safetensors";
    /// [`CHECKPOINT`] while it is written; renamed to it when whole.
    pub const CHECKPOINT_TMP: &str = "checkpoint.safetensors.tmp";
    /// The checkpoint's progress (JSON), beside [`CHECKPOINT`].
    pub const CHECKPOINT_META: &str = "checkpoint.json";
    /// The actor at the end of training: written by `trainer train`.
    pub const FINAL_ACTOR: &str = "final.actor.json";
    /// The best actor by the periodic evaluations: written by `trainer train`, exported by
    /// `trainer pipeline`.
    pub const BEST_ACTOR: &str = "best.actor.json";
    /// The folder of each evaluated actor (`step-N.actor.json`, with `keep_evaluated`): written
    /// by `trainer train`.
    pub const EVALS_DIR: &str = "evals";
    /// Where the training's time went (updates and environment steps per second): written by
    /// `trainer train`.
    pub const TIMING: &str = "timing.txt";
    /// An evaluation's figures per arm: written by `trainer eval`.
    pub const EVAL: &str = "eval.json";
    /// The paper's Fig. 4 (tether length error): drawn by `trainer eval`.
    pub const FIG4_PLOT: &str = "fig4_tether_length_error.png";
    /// The paper's Fig. 5 (position error): drawn by `trainer eval`.
    pub const FIG5_PLOT: &str = "fig5_position_error.png";
    /// The paper's Fig. 6 (velocity error): drawn by `trainer eval`.
    pub const FIG6_PLOT: &str = "fig6_velocity_error.png";
    /// The paper's Fig. 7 (elongation): drawn by `trainer eval`.
    pub const FIG7_PLOT: &str = "fig7_elongation.png";
    /// The paper's Fig. 8 (thrust): drawn by `trainer eval`.
    pub const FIG8_PLOT: &str = "fig8_thrust.png";
    /// `trainer pipeline`'s folders: the tether policy's training, the satellite policy's, the
    /// evaluation.
    pub const PIPELINE_TETHER: &str = "tether";
    pub const PIPELINE_SATELLITE: &str = "satellite";
    pub const PIPELINE_EVAL: &str = "eval";
    /// `trainer pipeline`'s exported policies.
    pub const PIPELINE_TETHER_POLICY: &str = "tether.policy";
    pub const PIPELINE_SATELLITE_POLICY: &str = "satellite.policy";
}
