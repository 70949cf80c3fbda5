//! The link of a run across two hosts (`sil run --remote`): what the plant's gateway wrote
//! into the run folder (`link.json`, `link.csv`), for summary.json, timing.json and report.md.
use std::path::Path;

use msgs::folder::run;
use serde_json::{json, Value};

use crate::stats::Latency;

/// link.json as written (null when the gateway wrote none) and the wire round trips of
/// link.csv (its last column, in ns; a torn last line is left out).
pub(super) fn read(out: &Path) -> (Value, Latency) {
    let link = msgs::file::read_bounded_text(&out.join(run::LINK), msgs::file::MAX_TEXT_LEN)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let text = std::fs::read_to_string(out.join(run::LINK_CSV)).unwrap_or_default();
    let us: Vec<f64> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f.len() == 6)
                .then(|| f[5].trim().parse::<u64>().ok())
                .flatten()
        })
        .map(|ns| ns as f64 * 1e-3)
        .collect();
    (link, Latency::of(&us))
}

/// How summary.json's `link` says the link was protected (`protection`, from the gateway), in
/// the words report.md and the console line use.
pub(super) fn protection(l: &Value) -> &str {
    l["protection"].as_str().unwrap_or(if l["tls"] == true {
        "mutual TLS"
    } else {
        "TCP"
    })
}

fn figures(l: &Latency) -> Value {
    if l.count == 0 {
        return Value::Null;
    }
    json!({"count": l.count, "p50": l.p50, "p99": l.p99, "p999": l.p999, "max": l.max})
}

/// summary.json's `link`: the gateway's counts, the wire round trip and, next to it, the
/// run's round trip from the plant's publication to its receipt of the answer; and the
/// plant gateway's restarts by sil (it stands in the controller's place, so these are also
/// the run's `controller_restarts` and `controller_exits`).
pub(super) fn summary(
    link: Value,
    rtt: &Latency,
    lat: &[(&str, Latency)],
    restarts: u32,
    exits: &[crate::record::ProcessExit],
) -> Value {
    let end_to_end = lat
        .iter()
        .find(|(n, _)| *n == "round_trip_us")
        .map_or(Value::Null, |(_, l)| figures(l));
    let mut v = json!({
        "round_trip_us": figures(rtt),
        "plant_round_trip_us": end_to_end,
        "method": "link round trip: from the plant gateway's send of a state to its receipt of \
                   the answer, less the time the controller's host held the state (both hosts' \
                   gateways stamp with their own monotonic clock; only durations cross); \
                   plant_round_trip_us is the run's round_trip_us (publication to receipt at \
                   the plant), which adds both hosts' iceoryx2 hops and the control step",
        "written": !link.is_null(),
        "gateway_restarts": restarts,
        "gateway_exits": exits,
    });
    if let (Some(m), Some(l)) = (v.as_object_mut(), link.as_object()) {
        for (k, x) in l {
            m.insert(k.clone(), x.clone());
        }
        let lost = l.get("states_lost").and_then(Value::as_u64).unwrap_or(0)
            + l.get("commands_lost").and_then(Value::as_u64).unwrap_or(0);
        m.insert("messages_lost".into(), json!(lost));
    }
    v
}
