//! `sil run --swap SECONDS:FILE`: pushes each policy when the plant's time reaches it, and
//! merges what was sent with the controller's swap record for `summary.json`.
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use controller::swap::record::{read_record, RecordKey, SwapRecord};
use serde_json::{json, Value};

/// Pushes each swap of `swaps` (sorted by time) when the plant's time reaches it; returns the
/// `policy_swaps` entries of summary.json.
pub(super) fn start_swapper(
    prefix: String,
    mut swaps: Vec<(f64, PathBuf)>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<Value>> {
    use controller::swap::client::push_policy;
    use msgs::ipc::PlantClock;
    swaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    msgs::ipc::quiet_logs();
    std::thread::spawn(move || {
        let mut out = Vec::new();
        let mut clock: Option<PlantClock> = None;
        for (t, file) in swaps {
            let bytes = controller::policy_cli::read_policy_file(&file);
            let hash = match bytes.as_deref().ok().and_then(msgs::policy::file_hash) {
                Some(h) => json!(format!("{h:08x}")),
                None => Value::Null,
            };
            let entry = |at_step: Value, outcome: &str, reason: String| {
                json!({"at_s": t, "at_step": at_step, "file": file.display().to_string(),
                       "hash": hash, "outcome": outcome, "reason": reason,
                       "source": "sil --swap"})
            };
            let bytes = match bytes {
                Ok(b) => b,
                Err(e) => {
                    out.push(entry(Value::Null, "rejected", e.to_string()));
                    continue;
                }
            };
            let mut reached = false;
            while !stop.load(Ordering::Relaxed) {
                if clock.is_none() {
                    clock = PlantClock::open(&prefix).ok();
                }
                if let Some((_, now)) = clock.as_mut().and_then(PlantClock::poll) {
                    if now >= t {
                        reached = true;
                        break;
                    }
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            if !reached {
                out.push(entry(
                    Value::Null,
                    "rejected",
                    format!("not sent: the run ended before the plant reached t = {t} s"),
                ));
                continue;
            }
            match push_policy(&prefix, &bytes, Duration::from_secs(10)) {
                Ok(ack) if ack.is_accepted() => {
                    out.push(entry(json!(ack.at_step), "accepted", String::new()))
                }
                Ok(ack) => out.push(entry(
                    json!(ack.at_step),
                    "rejected",
                    ack.reason().to_string(),
                )),
                Err(_) if stop.load(Ordering::Relaxed) => out.push(entry(
                    Value::Null,
                    "rejected",
                    "not acknowledged: the run ended while the policy was being sent".into(),
                )),
                Err(e) => out.push(entry(Value::Null, "rejected", e.to_string())),
            }
        }
        out
    })
}

/// The controller's swap record: the lines whose tag verifies under the run's record `key`
/// (a torn last line of a killed controller, and any line written or edited by anyone else,
/// are left out, as a restarted controller leaves them out).
pub fn read_swap_record(path: &Path, key: &RecordKey) -> Vec<SwapRecord> {
    read_record(path, Some(key))
        .map(|r| r.swaps)
        .unwrap_or_default()
}

/// `summary.json`'s `policy_swaps`: the swaps `sil --swap` sent, and every other swap the
/// controller recorded (pushed by `controller push-policy`, `trainer --push`, ...), ordered by
/// step. A controller record is matched to the `--swap` it acknowledged by (step, hash,
/// outcome).
pub fn merge_swaps(
    mut sent: Vec<Value>,
    record: &[SwapRecord],
    dt: f64,
    prefix: &str,
) -> Vec<Value> {
    let mut matched = vec![false; sent.len()];
    let mut external = Vec::new();
    for r in record {
        let hash = format!("{:08x}", r.hash);
        let sig = &r.signature;
        let hit = sent.iter().enumerate().position(|(i, s)| {
            !matched[i]
                && s["at_step"].as_u64() == Some(r.at_step)
                && s["hash"].as_str() == Some(hash.as_str())
                && s["outcome"].as_str() == Some(r.outcome())
        });
        match hit {
            Some(i) => {
                matched[i] = true;
                sent[i]["signature"] = json!(sig.status);
                sent[i]["signer"] = json!(sig.signer);
                sent[i]["counter"] = json!(sig.counter);
            }
            None => external.push(json!({
                "at_s": r.at_step as f64 * dt,
                "at_step": r.at_step,
                "file": Value::Null,
                "hash": hash,
                "role": r.role.map(|r| r.name()),
                "outcome": r.outcome(),
                "reason": r.reason,
                "signature": sig.status,
                "signer": sig.signer,
                "counter": sig.counter,
                "source": format!("pushed to {prefix}/policy"),
            })),
        }
    }
    sent.extend(external);
    // Stable: equal steps keep their order; unsent swaps (no step) go last.
    sent.sort_by_key(|s| s["at_step"].as_u64().unwrap_or(u64::MAX));
    sent
}
