//! The run log as a user meets it: `plant-sim simulate` writes `run.mcap` beside the trace
//! (read back here with the `mcap` crate's reader), `--no-mcap` writes none and the same
//! trace, the shipped Foxglove layout plots only fields the channels carry, every message
//! decodes by the schema in the file with every field set, and a log cut short keeps what it
//! had when a SIL run completes it.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use plant_sim::closed_loop::runlog::schema::{self, Kind, Msg};
use plant_sim::closed_loop::runlog::{self, Topic, CHANNELS};
use plant_sim::closed_loop::trace::TraceFile;
use prost::Message as _;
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

/// A message of an MCAP file decoded by the schema its channel carries in the file (a
/// protobuf `FileDescriptorSet`), strictly: every field set, none other.
fn decode(m: &mcap::Message<'_>) -> Result<Value, String> {
    let schema = m.channel.schema.as_ref().expect("a schema");
    assert_eq!(schema.encoding, "protobuf", "{}", m.channel.topic);
    assert_eq!(m.channel.message_encoding, "protobuf");
    let set = prost_types::FileDescriptorSet::decode(&schema.data[..]).unwrap();
    schema::to_json(&set, &schema.name, &m.data)
}

/// Every message of an MCAP file by topic: (log time, the message as JSON).
fn read(path: &Path) -> HashMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut by: HashMap<String, Vec<(u64, Value)>> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v = decode(&m).unwrap_or_else(|e| panic!("{e}"));
        by.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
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
                let got = m[f].as_f64().unwrap();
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
    assert_eq!(summary_of(&log), report);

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
            let mut msg = t.message();
            for f in fields.split('.') {
                let kind = msg.fields().into_iter().find(|(n, _)| *n == f);
                match kind {
                    Some((_, Kind::Part)) => msg = Msg::CommandPart,
                    Some(_) => {}
                    None => panic!("{panel}: {topic} has no field {fields}"),
                }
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
    assert_eq!(summary_of(&log), summary);
    let swap = &log["/policy_swaps"][0];
    assert_eq!(swap.0, runlog::log_time(0.03));
    assert_eq!(swap.1["hash"], "0000abcd");
    assert!(log["/events"]
        .iter()
        .any(|(_, e)| e["kind"] == "policy_swap"));
    let _ = std::fs::remove_dir_all(&d);
}

/// `/summary`'s summary, the JSON it carries as text.
fn summary_of(log: &HashMap<String, Vec<(u64, Value)>>) -> Value {
    assert_eq!(log["/summary"].len(), 1);
    serde_json::from_str(log["/summary"][0].1["summary"].as_str().unwrap()).unwrap()
}

#[test]
fn every_message_of_a_run_decodes_by_the_schema_in_the_file_with_every_field_set() {
    let d = tmp("schemas");
    let scenario = workspace().join("tests/scenarios/estimated.toml");
    let trace = d.join("trace.csv");
    simulate(&scenario, &trace, &[]);
    let path = d.join("run.mcap");
    // As a SIL run completes it: a swap on /policy_swaps and /events, summary.json on /summary.
    let swaps = vec![serde_json::json!({"at_step": 40, "hash": "0000abcd",
        "outcome": "rejected", "reason": "bad signature", "file": "t.pol", "source": "sil --swap"})];
    let summary = serde_json::json!({"passed": true, "steps": 500});
    runlog::complete_sil(&path, &swaps, &summary, 0.01).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut count: HashMap<String, usize> = HashMap::new();
    let mut first_state = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref().unwrap();
        let t = CHANNELS.iter().find(|t| t.name() == topic).unwrap();
        assert_eq!(schema.name, t.schema_name(), "{topic}");
        if let Err(e) = decode(&m) {
            panic!("{topic} at {} ns: {e}", m.log_time);
        }
        if topic == "/state" && first_state.is_none() {
            first_state = Some(m.data.to_vec());
        }
        *count.entry(topic).or_default() += 1;
    }
    // Every channel a simulated run writes, and those a SIL run adds, were checked.
    for t in CHANNELS.iter().filter(|t| **t != Topic::Timing) {
        assert!(
            count.get(t.name()).is_some_and(|&n| n > 0),
            "{}: {count:?}",
            t.name()
        );
    }
    // The reader refuses what a message with every field set must not be: one without a
    // field, with a field its schema does not have, a field twice, a field of another type.
    let good = first_state.unwrap();
    let set = schema::descriptor_set();
    let read = |b: &[u8]| schema::to_json(&set, "ttfs.State", b);
    read(&good).unwrap();
    // The last field, l13dot (tag 20), a double: its key and 8 bytes.
    use prost::encoding::{encode_key, WireType};
    let key = |tag: u32, wire: WireType| {
        let mut k = Vec::new();
        encode_key(tag, wire, &mut k);
        k
    };
    let double = key(20, WireType::SixtyFourBit);
    let (head, last) = good.split_at(good.len() - double.len() - 8);
    assert_eq!(&last[..double.len()], &double[..]);
    let e = read(head).unwrap_err();
    assert!(e.contains("lacks the field l13dot"), "{e}");
    let extra = key(21, WireType::SixtyFourBit);
    let e = read(&[&good[..], &extra, &[0; 8]].concat()).unwrap_err();
    assert!(e.contains("has no field 21"), "{e}");
    let e = read(&[&good[..], last].concat()).unwrap_err();
    assert!(e.contains("l13dot is set twice"), "{e}");
    let e = read(&[head, &key(20, WireType::Varint), &[1]].concat()).unwrap_err();
    assert!(e.contains("l13dot: wire type Varint"), "{e}");
    // The live view's summary message is the file's.
    let s = schema::to_json(&set, "ttfs.Summary", &runlog::summary_message(7, &summary)).unwrap();
    assert_eq!(s["summary"].as_str().unwrap(), summary.to_string());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_completed_log_is_in_log_time_order_with_the_swaps_at_their_steps() {
    let d = tmp("order");
    let scenario = workspace().join("scenarios/short.toml");
    simulate(&scenario, &d.join("trace.csv"), &[]);
    let path = d.join("run.mcap");
    // Two swaps mid-run, given out of order, and one without a step (at the end).
    let swap = |step: Value, hash: &str| {
        serde_json::json!({"at_step": step, "hash": hash, "outcome": "accepted",
            "reason": "", "file": "t.pol", "source": "sil --swap"})
    };
    let swaps = vec![
        swap(1200.into(), "0000aaaa"),
        swap(390.into(), "0000bbbb"),
        swap(Value::Null, "0000cccc"),
    ];
    let summary = serde_json::json!({"passed": true});
    runlog::complete_sil(&path, &swaps, &summary, 0.01).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // File order, as a streaming reader meets the messages.
    let seen: Vec<(u64, String, Value)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v = decode(&m).unwrap();
            (m.log_time, m.channel.topic.clone(), v)
        })
        .collect();
    for w in seen.windows(2) {
        assert!(
            w[0].0 <= w[1].0,
            "{} at {} ns before {} at {} ns",
            w[0].1,
            w[0].0,
            w[1].1,
            w[1].0
        );
    }
    let swapped: Vec<(u64, &str)> = seen
        .iter()
        .filter(|m| m.1 == "/policy_swaps")
        .map(|m| (m.0, m.2["hash"].as_str().unwrap()))
        .collect();
    let end = seen.iter().map(|m| m.0).max().unwrap();
    assert_eq!(
        swapped,
        [
            (runlog::log_time(3.9), "0000bbbb"),
            (runlog::log_time(12.0), "0000aaaa"),
            (end, "0000cccc")
        ]
    );
    // Each swap comes after its step's state.
    let at = |topic: &str, step: u64| {
        seen.iter()
            .position(|m| m.1 == topic && m.2["step"] == step)
            .unwrap()
    };
    assert!(at("/state", 390) < at("/policy_swaps", 390));
    assert!(at("/policy_swaps", 390) < at("/state", 391));
    assert_eq!(seen.last().unwrap().1, "/summary");
    let _ = std::fs::remove_dir_all(&d);
}
