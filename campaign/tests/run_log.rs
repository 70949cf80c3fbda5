//! The run log as a user meets it: `plant-sim simulate` writes `run.mcap` beside the trace
//! (read back here with the `mcap` crate's reader), `--no-mcap` writes none and the same
//! trace, the shipped Foxglove layout plots only fields the channels carry, every message
//! validates against its channel's strict schema, and a log cut short keeps what it had when
//! a SIL run completes it.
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

/// Checks `v` against the JSON Schema `schema` (at `at`, for the message). A strict checker of
/// the keywords the channels' schemas use (`type`, `properties`, `required`,
/// `additionalProperties`, `minimum`, `maximum`, and the annotations `title` and
/// `description`): a schema with any other keyword fails, so a keyword it cannot check is
/// never passed over.
fn validate(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    let s = schema
        .as_object()
        .ok_or_else(|| format!("{at}: the schema {schema} is not an object"))?;
    for k in s.keys() {
        let known = [
            "title",
            "description",
            "type",
            "properties",
            "required",
            "additionalProperties",
            "minimum",
            "maximum",
        ];
        if !known.contains(&k.as_str()) {
            return Err(format!("{at}: the checker does not know the keyword {k:?}"));
        }
    }
    if let Some(t) = s.get("type") {
        let types: Vec<&str> = match t {
            Value::String(t) => vec![t.as_str()],
            Value::Array(a) => a.iter().map(|x| x.as_str().unwrap()).collect(),
            _ => return Err(format!("{at}: type {t} is neither a name nor a list")),
        };
        let is = |ty: &str| match ty {
            "null" => v.is_null(),
            "boolean" => v.is_boolean(),
            "integer" => v.is_u64() || v.is_i64(),
            "number" => v.is_number(),
            "string" => v.is_string(),
            "object" => v.is_object(),
            "array" => v.is_array(),
            other => panic!("{at}: unknown type {other}"),
        };
        if !types.iter().any(|ty| is(ty)) {
            return Err(format!("{at} = {v} is not of type {t}"));
        }
    }
    if let Some(x) = v.as_f64() {
        if let Some(m) = s.get("minimum").and_then(Value::as_f64) {
            if x < m {
                return Err(format!("{at} = {v} is below the minimum {m}"));
            }
        }
        if let Some(m) = s.get("maximum").and_then(Value::as_f64) {
            if x > m {
                return Err(format!("{at} = {v} is above the maximum {m}"));
            }
        }
    }
    if let Some(o) = v.as_object() {
        let props = s.get("properties").and_then(Value::as_object);
        for r in s
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let r = r.as_str().unwrap();
            if !o.contains_key(r) {
                return Err(format!("{at} lacks the required field {r:?}"));
            }
        }
        for (k, x) in o {
            match props.and_then(|p| p.get(k)) {
                Some(sub) => validate(sub, x, &format!("{at}.{k}"))?,
                None if s.get("additionalProperties") == Some(&Value::Bool(false)) => {
                    return Err(format!(
                        "{at} has the field {k:?} its schema does not allow"
                    ))
                }
                None => {}
            }
        }
    }
    Ok(())
}

/// Every object schema in `schema` requires each property it names and allows no other.
fn assert_strict(schema: &Value, at: &str) {
    let Some(props) = schema.get("properties").and_then(Value::as_object) else {
        return;
    };
    let mut req: Vec<&str> = schema["required"]
        .as_array()
        .unwrap_or_else(|| panic!("{at} declares no required fields"))
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    req.sort();
    let mut names: Vec<&str> = props.keys().map(String::as_str).collect();
    names.sort();
    assert_eq!(req, names, "{at}: required is not every property");
    assert_eq!(schema["additionalProperties"], false, "{at}");
    for (k, sub) in props {
        assert_strict(sub, &format!("{at}.{k}"));
    }
}

#[test]
fn every_message_of_a_run_validates_against_its_channels_strict_schema() {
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
    let mut schemas: HashMap<String, Value> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let schema = schemas.entry(topic.clone()).or_insert_with(|| {
            let s: Value =
                serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data).unwrap();
            assert_strict(&s, &topic);
            s
        });
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        if let Err(e) = validate(schema, &v, &topic) {
            panic!("{e}\n{v}");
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
    // The checker refuses what a strict schema must: a missing field, an extra field, a
    // field of another type, a step that is not an integer.
    let state = &schemas["/state"];
    let good: Value = serde_json::from_slice(
        &mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .find(|m| m.channel.topic == "/state")
            .unwrap()
            .data,
    )
    .unwrap();
    validate(state, &good, "/state").unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Map<String, Value>)| {
        let mut v = good.clone();
        f(v.as_object_mut().unwrap());
        validate(state, &v, "/state").unwrap_err()
    };
    assert!(edit(&|o| drop(o.remove("x1"))).contains("required field \"x1\""));
    assert!(edit(&|o| drop(o.insert("extra".into(), 1.into()))).contains("does not allow"));
    assert!(edit(&|o| drop(o.insert("x1".into(), "1".into()))).contains("not of type"));
    assert!(edit(&|o| drop(o.insert("step".into(), Value::Null))).contains("not of type"));
    // The live view's summary message is the file's.
    let s: Value = serde_json::from_slice(&runlog::summary_json(7, &summary)).unwrap();
    validate(&Topic::Summary.schema(), &s, "/summary").unwrap();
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
            let v = serde_json::from_slice(&m.data).unwrap();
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
