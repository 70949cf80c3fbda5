//! Policies in a SIL run, across real processes: `sil run --tether-policy ... --swap T:FILE`
//! pushes policies into the running controller over `<prefix>/policy`; accepted ones take
//! effect exactly at the acknowledged step (the trace's policy column), rejected ones leave the
//! old one running and no step is missed; `--pd-only` runs without policies.
mod common;

use std::time::Duration;

use common::*;

const WATCHDOG: Duration = Duration::from_secs(180);

#[test]
fn swaps_in_a_realtime_run_land_at_their_acknowledged_steps() {
    let d = tmp("policy-swap");
    let (t1, t2, s1) = (d.join("t1.pol"), d.join("t2.pol"), d.join("s1.pol"));
    init_policy("tether", 1, &t1);
    init_policy("tether", 2, &t2);
    init_policy("satellite", 3, &s1);
    let bad = d.join("bad.pol");
    let mut b = std::fs::read(&t2).unwrap();
    b[12345] ^= 0x80;
    std::fs::write(&bad, b).unwrap();
    let out = d.join("run");
    let mut cmd = sil();
    cmd.args([
        "run",
        "--mode",
        "realtime",
        "--duration",
        "3",
        "--quiet",
        "--out",
    ])
    .arg(&out)
    .arg("--scenario")
    .arg(scenario("brief"))
    .arg("--tether-policy")
    .arg(&t1)
    .arg("--swap")
    .arg(format!("0.8:{}", t2.display()))
    .arg("--swap")
    .arg(format!("1.4:{}", bad.display()))
    .arg("--swap")
    .arg(format!("2.0:{}", s1.display()));
    let o = output_within(cmd, WATCHDOG, "sil run --swap");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = json(&out.join("summary.json"));
    let swaps = summary["policy_swaps"].as_array().unwrap();
    let outcomes: Vec<&str> = swaps
        .iter()
        .map(|s| s["outcome"].as_str().unwrap())
        .collect();
    assert_eq!(outcomes, ["accepted", "rejected", "accepted"], "{swaps:?}");
    assert!(swaps[1]["reason"]
        .as_str()
        .unwrap()
        .starts_with("policy rejected: CRC-32 mismatch"));
    assert_eq!(swaps[0]["file"].as_str().unwrap(), t2.display().to_string());
    let a1 = swaps[0]["at_step"].as_u64().unwrap();
    let a3 = swaps[2]["at_step"].as_u64().unwrap();
    // Not before the requested plant time (0.8 s = step 80, 2.0 s = step 200).
    assert!(a1 >= 80 && a3 >= 200 && a1 < a3, "{a1} {a3}");
    // Every step answered, and the hash changes exactly at the two acknowledged steps.
    let col = policy_column(&out.join("trace.csv"));
    assert_eq!(col.len(), 301);
    assert!(col.iter().enumerate().all(|(k, (s, _))| *s == k as u64));
    let changes: Vec<u64> = col
        .windows(2)
        .filter(|w| w[0].1 != w[1].1)
        .map(|w| w[1].0)
        .collect();
    assert_eq!(changes, [a1, a3]);
    assert_eq!(summary["monitor_trip"], serde_json::Value::Null);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Policy swaps"));
}

#[test]
fn pd_only_runs_without_policies() {
    let d = tmp("pd-only");
    let out = d.join("run");
    let mut cmd = sil();
    cmd.args([
        "run",
        "--duration",
        "2",
        "--quiet",
        "--pd-only",
        "--scenario",
    ])
    .arg(scenario("brief"))
    .arg("--out")
    .arg(&out);
    let o = output_within(cmd, WATCHDOG, "sil run --pd-only");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let col = policy_column(&out.join("trace.csv"));
    assert!(
        col.iter().all(|(_, h)| h
            .trim_start_matches("0x")
            .trim_start_matches('0')
            .is_empty()),
        "{:?}",
        &col[..3]
    );
    assert_eq!(
        json(&out.join("summary.json"))["policy_swaps"],
        serde_json::json!([])
    );
}
