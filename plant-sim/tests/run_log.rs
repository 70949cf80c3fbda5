//! The run log as a user meets it: `plant-sim simulate` writes `run.mcap` beside the trace
//! (read back here with the `mcap` crate's reader), `--no-mcap` writes none and the same
//! trace, the shipped Foxglove layout plots only fields the channels carry, and a log cut
//! short keeps what it had when a SIL run completes it.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use plant_sim::closed_loop::runlog::{self, Topic, CHANNELS};
use plant_sim::closed_loop::trace::TraceFile;
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-runlog-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn workspace() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn simulate(scenario: &Path, trace: &Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_plant-sim"))
        .arg("simulate")
        .arg("--scenario")
        .arg(scenario)
        .arg("--out")
        .arg(trace.parent().unwrap())
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The number `key` of the JSON object text `json`, parsed by Rust's correctly rounded
/// `f64::from_str` (serde_json's default float parsing may miss by an ulp).
fn raw_number(json: &str, key: &str) -> f64 {
    let pat = format!("\"{key}\":");
    let at = json
        .find(&pat)
        .unwrap_or_else(|| panic!("no {key} in {json}"))
        + pat.len();
    let end = json[at..].find([',', '}']).unwrap() + at;
    json[at..end].parse().unwrap()
}

/// Every message of an MCAP file by topic: (log time, JSON); the JSON text keeps the raw
/// text under the key "raw".
fn read(path: &Path) -> HashMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut by: HashMap<String, Vec<(u64, Value)>> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema", "{}", m.channel.topic);
        assert_eq!(m.channel.message_encoding, "json");
        by.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, {
                let mut v: Value = serde_json::from_slice(&m.data).unwrap();
                v["raw"] = Value::String(String::from_utf8(m.data.to_vec()).unwrap());
                v
            }));
    }
    by
}

#[test]
fn simulate_writes_a_log_whose_states_and_estimates_are_the_trace_rows() {
    let d = tmp("simulate");
    let scenario = workspace().join("tests/scenarios/estimated.toml");
    let trace = d.join("a/trace.csv");
    simulate(&scenario, &trace, &[]);
    let log = read(&d.join("a/run.mcap"));
    let t = TraceFile::read(&trace).unwrap();
    for (topic, suffix) in [("/state", ""), ("/estimate", "_est")] {
        let msgs = &log[topic];
        assert_eq!(msgs.len(), t.rows.len(), "{topic}");
        for (k, (lt, m)) in msgs.iter().enumerate() {
            assert_eq!(m["step"], k as u64);
            assert_eq!(*lt, runlog::log_time(t.numbers("t")[k]));
            for f in runlog::state_fields() {
                let want = t.numbers(&format!("{f}{suffix}"))[k];
                let got = raw_number(m["raw"].as_str().unwrap(), f);
                assert_eq!(got.to_bits(), want.to_bits(), "{topic} {f} {k}");
            }
        }
    }
    // The command is its PD part plus the rest, field by field.
    for (_, c) in &log["/command"] {
        for f in runlog::COMMAND_FIELDS {
            let (all, pd, rest) = (
                c[f].as_f64().unwrap(),
                c["pd"][f].as_f64().unwrap(),
                c["learned"][f].as_f64().unwrap(),
            );
            assert!(
                (pd + rest - all).abs() <= 1e-12 * all.abs().max(1.0),
                "{f}: {c}"
            );
        }
    }
    // An in-process run has no SIL stamps; its summary is report.json.
    assert!(!log.contains_key("/timing"));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("a/report.json")).unwrap()).unwrap();
    assert_eq!(log["/summary"].len(), 1);
    assert_eq!(log["/summary"][0].1["summary"], report);

    let b = d.join("b/trace.csv");
    simulate(&scenario, &b, &["--no-mcap"]);
    assert!(!d.join("b/run.mcap").exists());
    assert!(std::fs::read(&trace).unwrap() == std::fs::read(&b).unwrap());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_shipped_foxglove_layout_plots_fields_the_channels_carry() {
    let text =
        std::fs::read_to_string(workspace().join("assets/foxglove/ttfs-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let mut n = 0;
    for (panel, cfg) in layout["configById"].as_object().unwrap() {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, fields) = path.split_once('.').unwrap();
            let t = CHANNELS
                .iter()
                .find(|t| t.name() == topic)
                .unwrap_or_else(|| panic!("{panel}: no channel {topic}"));
            let mut schema = t.schema();
            for f in fields.split('.') {
                schema = schema["properties"][f].clone();
                assert!(!schema.is_null(), "{panel}: {topic} has no field {fields}");
            }
            n += 1;
        }
        if let Some(topic) = cfg.get("topicToRender").and_then(Value::as_str) {
            assert_eq!(topic, Topic::Events.name());
            assert_eq!(Topic::Events.schema_name(), "foxglove.Log");
        }
    }
    assert!(n >= 15, "only {n} plotted paths");
}

#[test]
fn completing_a_log_cut_short_keeps_its_messages_and_adds_the_swaps_and_summary() {
    let d = tmp("cut");
    let scenario = workspace().join("scenarios/short.toml");
    let trace = d.join("trace.csv");
    simulate(&scenario, &trace, &[]);
    let path = d.join("run.mcap");
    let whole = read(&path)["/state"].len();
    // A plant killed in the middle: the file stops there, with no summary or footer.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let swaps = vec![
        serde_json::json!({"at_step": 3, "hash": "0000abcd", "outcome": "accepted",
                                        "reason": "", "file": "t.pol", "source": "sil --swap"}),
    ];
    let summary = serde_json::json!({"passed": false, "steps": 7});
    let note = runlog::complete_sil(&path, &swaps, &summary, 0.01).unwrap();
    assert!(note.unwrap().contains("was cut short"));
    let log = read(&path);
    let kept = log["/state"].len();
    assert!(kept > 0 && kept < whole, "{kept} of {whole}");
    assert_eq!(log["/summary"][0].1["summary"], summary);
    let swap = &log["/policy_swaps"][0];
    assert_eq!(swap.0, runlog::log_time(0.03));
    assert_eq!(swap.1["hash"], "0000abcd");
    assert!(log["/events"]
        .iter()
        .any(|(_, e)| e["kind"] == "policy_swap"));
    let _ = std::fs::remove_dir_all(&d);
}
