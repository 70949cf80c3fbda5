//! The records a run leaves in its folder, typed: summary.json ([`Summary`]) on the plant's
//! host, controller-host.json ([`HostSummary`]) on the controller's host of a run across two
//! hosts, and their parts the launcher collects while the run flies ([`PolicySwap`],
//! [`ProcessExit`]). docs/sil.md describes every field.
//!
//! The fields of each record are declared in the order of their names: the files keep the
//! sorted keys they had when they were built as `serde_json::Value` maps. Parts that are
//! another process's record (plant.json's `report` and `live`, pil.json, link.json, the
//! policy plan) stay JSON values here, keys sorted, as those processes wrote them.
use serde::Serialize;
use serde_json::Value;

/// summary.json's `version`: raised when a field changes its meaning or goes away (a new
/// field keeps it).
pub const SUMMARY_VERSION: u32 = 1;

/// controller-host.json's `version`, as [`SUMMARY_VERSION`].
pub const HOST_SUMMARY_VERSION: u32 = 1;

/// summary.json: what ran and how it went.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// `sil` or `pil`.
    pub controller: &'static str,
    pub controller_exits: Vec<ProcessExit>,
    pub controller_restarts: u32,
    /// plant.json's stats (null: the plant did not report them).
    pub deadline_misses: Option<u64>,
    pub envelope: Envelope,
    pub failures: Vec<String>,
    pub faults: Faults,
    /// The firmware ELF a PIL run flies (null in a SIL run).
    pub firmware: Option<Firmware>,
    pub late_commands: Option<u64>,
    /// The link of a run across two hosts (`--remote`; absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<Value>,
    /// plant.json's `live` (the `--live` view's figures; null without one).
    pub live: Value,
    /// The run's MCAP log in the run folder (null: none).
    pub mcap: Option<&'static str>,
    pub missed_commands: Option<u64>,
    /// `lockstep` or `realtime`.
    pub mode: &'static str,
    /// controller.log's line on the safety monitor's trip (null: it did not trip).
    pub monitor_trip: Option<String>,
    pub non_finite_trace_values: u64,
    pub pass_criteria: PassCriteria,
    pub passed: bool,
    /// pil.json of a PIL run (null otherwise).
    pub pil: Value,
    pub plant_loop_wall_s: Option<f64>,
    /// The start policies as planned (`PolicyPlan::to_json`).
    pub policies: Value,
    pub policies_flown: Vec<PolicyFlown>,
    pub policy_signatures: PolicySignatures,
    pub policy_store: Vec<StoreEvent>,
    pub policy_swaps: Vec<PolicySwap>,
    pub prefix: String,
    pub rejected_commands: Option<u64>,
    /// plant.json's `report` (steady-state figures null without a steady state; null when
    /// the plant wrote none).
    pub report: Value,
    pub republished_states: Option<u64>,
    pub safe_mode_entries: Option<u64>,
    pub safe_mode_steps: Option<u64>,
    /// The scenario's name.
    pub scenario: String,
    /// The scenario file (null: the built-in deployment).
    pub scenario_file: Option<String>,
    pub sequence_gaps: Option<u64>,
    pub speedup_vs_realtime: Option<f64>,
    pub steady_state: SteadyState,
    /// Rows of the trace.
    pub steps: u64,
    pub steps_planned: u64,
    pub stopped_by_signal: Option<bool>,
    pub timing_malformed_lines: usize,
    pub trace_malformed_lines: u64,
    pub trace_rows: u64,
    pub trace_safe_mode_rows: u64,
    pub unexpected_commands: Option<u64>,
    /// [`SUMMARY_VERSION`].
    pub version: u32,
    pub wall_s: f64,
}

/// One exit of a supervised process (a controller, or a gateway in its place).
#[derive(Debug, Clone, Serialize)]
pub struct ProcessExit {
    /// Seconds since the pair started (absent for a gateway that ended before it joined).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at_s: Option<f64>,
    pub pid: u32,
    /// How it ended (`exit code 0`, `signal 9 (SIGKILL)`).
    pub status: String,
}

/// summary.json's `envelope`: the steps the learned terms flew outside their training bounds.
#[derive(Debug, Clone, Serialize)]
pub struct Envelope {
    /// controller.log's line on the first exit.
    pub first_exit: Option<String>,
    pub first_exit_step: Option<u64>,
    pub satellite_steps_outside: u64,
    pub tether_steps_outside: u64,
}

/// summary.json's `faults`: the fault injected, what the detector found and did.
#[derive(Debug, Clone, Serialize)]
pub struct Faults {
    /// plant.json's `report.fault_detection`.
    pub detected: Value,
    /// The scenario has a `[fault_detection]`.
    pub detector: bool,
    /// plant.json's `report.fault`.
    pub injected: Value,
    /// plant.json's `report.thruster_isolated` (absent when no latch valve closed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub isolated: Option<Value>,
    /// What a thrust detection asks of the failing satellite's tethers (null: no detector).
    pub reallocation: Option<ReallocationFigures>,
    /// plant.json's `report.formation_rides` (absent when the formation did not ride).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rides: Option<Value>,
}

/// summary.json's `faults.reallocation`.
#[derive(Debug, Clone, Serialize)]
pub struct ReallocationFigures {
    pub gain: f64,
    pub max_shift_m: f64,
}

/// summary.json's `firmware`.
#[derive(Debug, Clone, Serialize)]
pub struct Firmware {
    pub file: String,
    pub sha256: String,
    pub source: String,
}

/// summary.json's `pass_criteria`: the scenario's `[pass]` (null: not asked).
#[derive(Debug, Clone, Serialize)]
pub struct PassCriteria {
    pub max_missed_commands: Option<u64>,
    pub max_peak_tension: Option<f64>,
    pub max_position_error: Option<f64>,
    pub max_safe_mode_steps: Option<u64>,
    pub max_tether_length_error: Option<f64>,
    pub min_peak_tension: Option<f64>,
}

/// summary.json's `policy_signatures`.
#[derive(Debug, Clone, Serialize)]
pub struct PolicySignatures {
    /// `signed` or `unsigned`.
    pub status: &'static str,
    pub trust_file: Option<String>,
    pub trusted_key: Option<String>,
}

/// summary.json's `steady_state`.
#[derive(Debug, Clone, Serialize)]
pub struct SteadyState {
    pub available: bool,
    /// Why the run has no steady-state figures (null: it has them).
    pub reason: Option<String>,
}

/// One entry of summary.json's `policy_store`: what a controller start did with the run's
/// policy store.
#[derive(Debug, Clone, Serialize)]
pub struct StoreEvent {
    /// controller.log's line, after `policy store: `.
    pub detail: String,
    pub hash: Option<String>,
    /// `resumed` or `refused`.
    pub outcome: String,
    pub role: String,
}

/// One entry of summary.json's `policies_flown`.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyFlown {
    /// The first step flown with it (null: from a restart).
    pub from_step: Option<u64>,
    pub hash: Option<String>,
    pub role: Option<String>,
    pub source: String,
}

/// One entry of summary.json's `policy_swaps`: a swap `sil --swap` sent, or one the controller
/// recorded that another process pushed.
#[derive(Debug, Clone, Serialize)]
pub struct PolicySwap {
    /// When it was (to be) sent [s of plant time].
    pub at_s: f64,
    /// The step the controller acknowledged it at (null: never acknowledged).
    pub at_step: Option<u64>,
    /// The signature's counter. This and `signature`, `signer`: absent for a `--swap` the
    /// controller's record does not hold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub counter: Option<Option<u64>>,
    /// The file `--swap` sent (null: pushed by another process).
    pub file: Option<String>,
    pub hash: Option<String>,
    /// `accepted` or `rejected`.
    pub outcome: String,
    pub reason: String,
    /// The slot the controller's record names (absent for a `--swap`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub role: Option<Option<String>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signature: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signer: Option<Option<String>>,
    /// `sil --swap` or `pushed to PREFIX/policy`.
    pub source: String,
}

impl PolicySwap {
    pub fn accepted(&self) -> bool {
        self.outcome == "accepted"
    }
}

/// controller-host.json: how the controller's host of a run across two hosts went
/// (`sil run-controller`).
#[derive(Debug, Clone, Serialize)]
pub struct HostSummary {
    /// The plant host's endpoint (`--connect`).
    pub connect: String,
    pub controller_exits: Vec<ProcessExit>,
    pub controller_restarts: u32,
    pub failures: Vec<String>,
    /// The gateway's last line.
    pub gateway: Option<String>,
    pub gateway_exits: Vec<ProcessExit>,
    pub gateway_restarts: u32,
    /// `--insecure` (absent when the gateway ended before it joined a run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub insecure: Option<bool>,
    /// The run joined, by its prefix on the plant's host (null: none).
    pub joined: Option<String>,
    /// `--link-key` given (absent as `insecure`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link_key: Option<bool>,
    pub passed: bool,
    pub prefix: String,
    pub tls: bool,
    /// [`HOST_SUMMARY_VERSION`].
    pub version: u32,
    pub wall_s: f64,
}

/// A record as the file holds it: pretty JSON and a final newline.
pub fn to_file_text(record: &impl Serialize) -> String {
    serde_json::to_string_pretty(record).unwrap_or_default() + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bytes a record writes are those of the same record as a sorted JSON map (what
    /// the files held when they were built as `serde_json::Value`).
    fn sorted_bytes(record: &impl Serialize) {
        let typed = to_file_text(record);
        let value = serde_json::to_value(record).unwrap();
        assert_eq!(typed, to_file_text(&value));
    }

    fn swap() -> PolicySwap {
        PolicySwap {
            at_s: 1.0,
            at_step: None,
            counter: None,
            file: Some("t2.pol".into()),
            hash: Some("e2ea7228".into()),
            outcome: "rejected".into(),
            reason: "not sent: the run ended before the plant reached t = 1 s".into(),
            role: None,
            signature: None,
            signer: None,
            source: "sil --swap".into(),
        }
    }

    #[test]
    fn a_swap_keeps_its_keys_sorted_and_leaves_out_what_the_record_did_not_hold() {
        let sent = swap();
        sorted_bytes(&sent);
        let v = serde_json::to_value(&sent).unwrap();
        for absent in ["counter", "role", "signature", "signer"] {
            assert!(v.get(absent).is_none(), "{absent} in {v}");
        }
        assert_eq!(v["at_step"], Value::Null);
        let pushed = PolicySwap {
            at_step: Some(113),
            counter: Some(None),
            file: None,
            role: Some(Some("tether".into())),
            signature: Some("unchecked".into()),
            signer: Some(None),
            source: "pushed to ttfs-1-ab/policy".into(),
            ..swap()
        };
        sorted_bytes(&pushed);
        let v = serde_json::to_value(&pushed).unwrap();
        assert_eq!(v["counter"], Value::Null);
        assert_eq!(v["signer"], Value::Null);
        assert_eq!(v["role"], "tether");
    }

    #[test]
    fn the_controller_hosts_record_keeps_its_keys_sorted() {
        let exit = ProcessExit {
            at_s: Some(0.25),
            pid: 7,
            status: "exit code 0".into(),
        };
        let host = HostSummary {
            connect: "tcp/10.0.0.1:7447".into(),
            controller_exits: vec![exit.clone()],
            controller_restarts: 0,
            failures: Vec::new(),
            gateway: Some("ttfs-gateway controller: done".into()),
            gateway_exits: vec![ProcessExit { at_s: None, ..exit }],
            gateway_restarts: 0,
            insecure: Some(false),
            joined: Some("ttfs-1-ab".into()),
            link_key: Some(true),
            passed: true,
            prefix: "ttfs-2-cd".into(),
            tls: false,
            version: HOST_SUMMARY_VERSION,
            wall_s: 3.5,
        };
        sorted_bytes(&host);
        let v = serde_json::to_value(&host).unwrap();
        assert!(v["gateway_exits"][0].get("at_s").is_none());
        assert_eq!(v["version"], 1);
    }
}
