//! `sil run --swap SECONDS:FILE`: pushes each policy when the plant's time reaches it, and
//! merges what was sent with the controller's swap record for `summary.json`.
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use controller::swap::record::{read_record, RecordKey, SwapRecord};

use crate::record::PolicySwap;

/// Pushes each swap of `swaps` (sorted by time) when the plant's time reaches it; returns the
/// `policy_swaps` entries of summary.json.
pub(super) fn start_swapper(
    prefix: String,
    mut swaps: Vec<(f64, PathBuf)>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<PolicySwap>> {
    use controller::swap::client::push_policy;
    use msgs::ipc::PlantClock;
    swaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    msgs::ipc::quiet_logs();
    std::thread::spawn(move || {
        let mut out = Vec::new();
        let mut clock: Option<PlantClock> = None;
        for (t, file) in swaps {
            let bytes = controller::policy_cli::read_policy_file(&file);
            let hash = bytes
                .as_deref()
                .ok()
                .and_then(msgs::policy::file_hash)
                .map(|h| format!("{h:08x}"));
            let entry = |at_step: Option<u64>, outcome: &str, reason: String| PolicySwap {
                at_s: t,
                at_step,
                counter: None,
                file: Some(file.display().to_string()),
                hash: hash.clone(),
                outcome: outcome.to_string(),
                reason,
                role: None,
                signature: None,
                signer: None,
                source: "sil --swap".to_string(),
            };
            let bytes = match bytes {
                Ok(b) => b,
                Err(e) => {
                    out.push(entry(None, "rejected", e.to_string()));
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
                    None,
                    "rejected",
                    format!("not sent: the run ended before the plant reached t = {t} s"),
                ));
                continue;
            }
            match push_policy(&prefix, &bytes, Duration::from_secs(10)) {
                Ok(ack) if ack.is_accepted() => {
                    out.push(entry(Some(ack.at_step), "accepted", String::new()))
                }
                Ok(ack) => out.push(entry(
                    Some(ack.at_step),
                    "rejected",
                    ack.reason().to_string(),
                )),
                Err(_) if stop.load(Ordering::Relaxed) => out.push(entry(
                    None,
                    "rejected",
                    "not acknowledged: the run ended while the policy was being sent".into(),
                )),
                Err(e) => out.push(entry(None, "rejected", e.to_string())),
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
    mut sent: Vec<PolicySwap>,
    record: &[SwapRecord],
    dt: f64,
    prefix: &str,
) -> Vec<PolicySwap> {
    let mut matched = vec![false; sent.len()];
    let mut external = Vec::new();
    for r in record {
        let hash = format!("{:08x}", r.hash);
        let sig = &r.signature;
        let hit = sent.iter().enumerate().position(|(i, s)| {
            !matched[i]
                && s.at_step == Some(r.at_step)
                && s.hash.as_deref() == Some(hash.as_str())
                && s.outcome == r.outcome()
        });
        match hit {
            Some(i) => {
                matched[i] = true;
                sent[i].signature = Some(sig.status.clone());
                sent[i].signer = Some(sig.signer.clone());
                sent[i].counter = Some(sig.counter);
            }
            None => external.push(PolicySwap {
                at_s: r.at_step as f64 * dt,
                at_step: Some(r.at_step),
                counter: Some(sig.counter),
                file: None,
                hash: Some(hash),
                outcome: r.outcome().to_string(),
                reason: r.reason.clone(),
                role: Some(r.role.map(|r| r.name().to_string())),
                signature: Some(sig.status.clone()),
                signer: Some(sig.signer.clone()),
                source: format!("pushed to {prefix}/policy"),
            }),
        }
    }
    sent.extend(external);
    // Stable: equal steps keep their order; unsent swaps (no step) go last.
    sent.sort_by_key(|s| s.at_step.unwrap_or(u64::MAX));
    sent
}
