//! Signed policies across real processes: a controller that trusts a key (the scenario's
//! `[policies] trust`, passed by `sil run` as `controller run --trust`) refuses unsigned,
//! foreign-key, wrong-role and replayed pushes, each with its own reason, and keeps flying its
//! policy without a missed command; a restarted controller verifies its policy store again,
//! refuses a stored file edited or rolled back while it was down and flies the newest accepted
//! policy that still verifies. An edited swap record cannot make it resume a policy the run
//! never received, and the highest counter accepted outlives the run.
mod common;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;
use plant_sim::closed_loop::timing::Applied;

const WATCHDOG: Duration = Duration::from_secs(180);

/// `controller keys init --out DIR`; returns (secret, public) key files.
fn keys(dir: &Path) -> (PathBuf, PathBuf) {
    let o = controller()
        .args(["keys", "init", "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (
        dir.join("policy-signing.key"),
        dir.join("policy-signing.pub"),
    )
}

/// `controller policy sign --key KEY FILE --out OUT --counter N`.
fn sign(key: &Path, file: &Path, out: &Path, counter: u64) {
    let o = controller()
        .args(["policy", "sign", "--key"])
        .arg(key)
        .arg(file)
        .arg("--out")
        .arg(out)
        .arg(format!("--counter={counter}"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The 32 bytes of a key file (`ttfs-policy-key ed25519 KIND HEX`).
fn key_bytes(path: &Path) -> [u8; 32] {
    let text = std::fs::read_to_string(path).unwrap();
    let hex = text.split_whitespace().last().unwrap();
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap();
    }
    k
}

/// A copy of the test scenario `name` that trusts `public`, with `more` in its `[policies]`.
fn trusting(name: &str, public: &Path, dir: &Path, more: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name)).unwrap();
    let f = dir.join(format!("{name}-trusted.toml"));
    std::fs::write(
        &f,
        format!(
            "{text}\n[policies]\ntrust = \"{}\"\n{more}",
            public.display()
        ),
    )
    .unwrap();
    f
}

#[test]
fn a_trusting_controller_refuses_four_bad_uploads_each_for_its_reason_and_keeps_flying() {
    let d = tmp("signed-refusals");
    let (secret, public) = keys(&d.join("keys"));
    let (other, _) = keys(&d.join("other-keys"));
    let (t1, t2) = (d.join("t1.pol"), d.join("t2.pol"));
    init_policy("tether", 1, &t1);
    init_policy("tether", 2, &t2);
    let start = d.join("start.pol");
    sign(&secret, &t1, &start, 5);
    // The four refusals: unsigned; signed by another key; signed for the satellite slot (a
    // signer's mistake the role byte catches); an older counter than the start policy's.
    let foreign = d.join("foreign.pol");
    sign(&other, &t2, &foreign, 9);
    let wrong_role = d.join("wrong-role.pol");
    let signed = msgs::policy::sign(
        &std::fs::read(&t2).unwrap(),
        msgs::policy::Role::Satellite,
        9,
        &key_bytes(&secret),
    )
    .unwrap();
    std::fs::write(&wrong_role, signed).unwrap();
    let replayed = d.join("replayed.pol");
    sign(&secret, &t2, &replayed, 5);
    let good = d.join("good.pol");
    sign(&secret, &t2, &good, 6);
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
    // The tether level only: the shipped satellite policy is not signed.
    .arg(trusting("brief", &public, &d, "satellite = \"none\"\n"))
    .arg("--tether-policy")
    .arg(&start);
    for (t, f) in [
        (0.4, &t2),
        (0.8, &foreign),
        (1.2, &wrong_role),
        (1.6, &replayed),
        (2.0, &good),
    ] {
        cmd.arg("--swap").arg(format!("{t}:{}", f.display()));
    }
    let o = output_within(cmd, WATCHDOG, "sil run (trusted)");
    let summary = json(&out.join("summary.json"));
    assert!(
        o.status.success(),
        "{}\n{summary:#}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        summary["policy_signatures"]["status"], "signed",
        "{summary:#}"
    );
    let swaps = summary["policy_swaps"].as_array().unwrap();
    let got: Vec<(&str, &str)> = swaps
        .iter()
        .map(|s| {
            (
                s["outcome"].as_str().unwrap(),
                s["signature"].as_str().unwrap_or(""),
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            ("rejected", "unsigned"),
            ("rejected", "foreign-key"),
            ("rejected", "wrong-role"),
            ("rejected", "replayed"),
            ("accepted", "verified"),
        ],
        "{swaps:#?}"
    );
    let reasons: Vec<&str> = swaps[..4]
        .iter()
        .map(|s| s["reason"].as_str().unwrap())
        .collect();
    assert!(reasons[0].contains("unsigned"), "{reasons:?}");
    assert!(reasons[1].contains("not by the trusted key"), "{reasons:?}");
    assert!(
        reasons[2].contains("signed for the satellite slot"),
        "{reasons:?}"
    );
    assert!(
        reasons[3].contains("counter 5 is not above 5"),
        "{reasons:?}"
    );
    // The swap record says the same for each.
    let record = std::fs::read_to_string(out.join("policy-swaps.jsonl")).unwrap();
    for code in [
        "unsigned",
        "foreign-key",
        "wrong-role",
        "replayed",
        "verified",
    ] {
        assert!(
            record.contains(&format!("\"signature\":\"{code}\"")),
            "{code}: {record}"
        );
    }
    // The start policy flew until the accepted swap, every step answered.
    assert_eq!(summary["missed_commands"], 0, "{summary:#}");
    let col = policy_column(&out.join("trace.csv"));
    assert_eq!(col.len(), 301);
    let changes: Vec<u64> = col
        .windows(2)
        .filter(|w| w[0].1 != w[1].1)
        .map(|w| w[1].0)
        .collect();
    assert_eq!(
        changes,
        [swaps[4]["at_step"].as_u64().unwrap()],
        "{swaps:#?}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("Signatures: signed"), "{report}");
    assert!(report.contains("| rejected | replayed ("), "{report}");
}

#[test]
fn a_trusting_run_refuses_an_unsigned_start_policy_before_it_starts_and_a_plain_run_says_unsigned()
{
    let d = tmp("signed-start");
    let (_, public) = keys(&d.join("keys"));
    let t1 = d.join("t1.pol");
    init_policy("tether", 1, &t1);
    let out = d.join("refused");
    let mut cmd = sil();
    cmd.args(["run", "--duration", "1", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(trusting("brief", &public, &d, ""))
        .arg("--tether-policy")
        .arg(&t1);
    let o = output_within(cmd, WATCHDOG, "sil run (unsigned start)");
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("[policies] trust: the tether start policy") && err.contains("unsigned"),
        "{err}"
    );
    // Without a trust key the run flies it and says it is unsigned.
    let out = d.join("plain");
    let mut cmd = sil();
    cmd.args(["run", "--duration", "1", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(scenario("brief"))
        .arg("--tether-policy")
        .arg(&t1);
    let o = output_within(cmd, WATCHDOG, "sil run (unsigned)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["policy_signatures"]["status"], "unsigned");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("Signatures: unsigned"), "{report}");
}

fn read_pid(path: &Path) -> u32 {
    wait_for_file(path, WATCHDOG);
    loop {
        if let Ok(p) = std::fs::read_to_string(path).unwrap().trim().parse() {
            return p;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A stored file edited (its CRC made good again, and the swap record made to list its hash
/// as accepted), or replaced by an older signed policy this run had accepted, while the
/// controller is down: the restarted controller verifies the store again and refuses both with
/// the reason (controller.log, summary.json, report.md). It then flies, per level, the newest
/// accepted policy whose stored file still verifies (the tether's t2, accepted before the
/// rolled-back t3), and the start policy where none does (the satellite's).
#[test]
fn a_restarted_trusting_controller_refuses_a_stored_policy_edited_or_rolled_back() {
    let d = tmp("signed-store");
    let (secret, public) = keys(&d.join("keys"));
    let pol = |role: &str, seed: u32, counter: u64| {
        let raw = d.join(format!("{role}-{seed}.raw"));
        init_policy(role, seed, &raw);
        let f = d.join(format!("{role}-{seed}.pol"));
        sign(&secret, &raw, &f, counter);
        f
    };
    let (t1, t2, t3) = (
        pol("tether", 1, 1),
        pol("tether", 2, 2),
        pol("tether", 3, 3),
    );
    let (s1, s2) = (pol("satellite", 4, 1), pol("satellite", 5, 2));
    let out = d.join("o");
    let mut child = sil()
        .args(["run", "--mode", "realtime", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(trusting("fault", &public, &d, ""))
        .arg("--tether-policy")
        .arg(&t1)
        .arg("--satellite-policy")
        .arg(&s1)
        .arg("--swap")
        .arg(format!("0.3:{}", t2.display()))
        .arg("--swap")
        .arg(format!("0.5:{}", s2.display()))
        .arg("--swap")
        .arg(format!("0.7:{}", t3.display()))
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let first = read_pid(&out.join("controller.pid"));
    let record = out.join("policy-swaps.jsonl");
    let waiting = Instant::now();
    while std::fs::read_to_string(&record).map_or(0, |t| t.matches("\"accepted\"").count()) < 3 {
        assert!(
            waiting.elapsed() < WATCHDOG,
            "the swaps were never accepted"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // The store is written before the record lists a swap: each accepted file is there,
    // under its own name.
    let store = out.join("policy-store");
    let stored = |role: &str, f: &Path| store.join(store_name(role, f));
    for (role, f) in [("tether", &t2), ("tether", &t3), ("satellite", &s2)] {
        assert_eq!(
            std::fs::read(stored(role, f)).ok(),
            Some(std::fs::read(f).unwrap()),
            "{role} {}",
            f.display()
        );
    }
    // Rolled back: the store's t3 file becomes t2, accepted earlier in this run.
    std::fs::copy(&t2, stored("tether", &t3)).unwrap();
    // Edited: a weight of the stored satellite file changes and the CRC is made good, in
    // place and under the name of its new hash, and a line naming the edited file as accepted
    // (untagged: only the run's controllers have the record key) is appended to the record.
    let sat = stored("satellite", &s2);
    let mut b = std::fs::read(&sat).unwrap();
    let n = b.len();
    b[n / 2] ^= 0x01;
    let crc = msgs::policy::crc32(&b[..n - 4]);
    b[n - 4..].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(&sat, &b).unwrap();
    let edited = format!("{:08x}", crc);
    let edited_file = d.join("edited.policy");
    std::fs::write(&edited_file, &b).unwrap();
    std::fs::write(store.join(store_name("satellite", &edited_file)), &b).unwrap();
    let mut r = std::fs::OpenOptions::new()
        .append(true)
        .open(&record)
        .unwrap();
    std::io::Write::write_all(
        &mut r,
        format!(
            "{{\"at_step\":60,\"role\":\"satellite\",\"hash\":\"{edited}\",\"outcome\":\"accepted\",\
             \"reason\":\"\",\"signature\":\"verified\",\"signer\":null,\"counter\":2}}\n"
        )
        .as_bytes(),
    )
    .unwrap();
    drop(r);
    let st = std::process::Command::new("kill")
        .args(["-KILL", &first.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "the run did not complete: {summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    let ctl_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    let (h2, hs1) = (policy_hash(&t2), policy_hash(&s1));
    let events = summary["policy_store"].as_array().unwrap();
    let refused = |role: &str| -> Vec<String> {
        events
            .iter()
            .filter(|e| e["role"] == role && e["outcome"] == "refused")
            .map(|e| e["detail"].as_str().unwrap().to_string())
            .collect()
    };
    let resumed: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["outcome"] == "resumed")
        .collect();
    let t = refused("tether");
    assert_eq!(t.len(), 1, "{summary:#}");
    assert!(t[0].contains("counter 2 is below 3"), "{}", t[0]);
    // The tether falls back to t2, whose own file verifies; its counter stays the last
    // accepted, 3, for the pushes to come.
    assert_eq!(resumed.len(), 1, "{summary:#}");
    assert_eq!(resumed[0]["role"], "tether");
    assert_eq!(resumed[0]["hash"], format!("{h2:08x}").as_str());
    assert!(
        ctl_log.contains(&format!("policy store: resumed tether policy {h2:08x}")),
        "{ctl_log}"
    );
    let detail = resumed[0]["detail"].as_str().unwrap();
    assert!(detail.contains("verified, counter 2"), "{detail}");
    // Both satellite files are refused: the accepted s2's, edited in place (its signature),
    // and the edited one the forged record line names (no tagged line lists it).
    let s = refused("satellite");
    assert_eq!(s.len(), 2, "{summary:#}");
    assert!(
        s.iter().all(|d| d.ends_with("the start policy flies")),
        "{s:#?}"
    );
    assert!(s[0].contains("does not match the file's bytes"), "{s:#?}");
    assert!(
        s[1].contains(&format!("satellite policy {edited}"))
            && s[1].contains("is not that of a satellite swap accepted in this run"),
        "{s:#?}"
    );
    assert!(
        ctl_log.contains("swap record: 1 line(s) of the swap record are not believed")
            && ctl_log.contains("it carries no tag"),
        "{ctl_log}"
    );
    // The run goes on with t2 and the satellite start policy, answered again after the restart.
    assert_eq!(last_applied(&out.join("timing.csv")), Applied::Answer);
    let col = policy_column(&out.join("trace.csv"));
    assert_eq!(
        col.last().unwrap().1,
        format!("{:08x}", msgs::policy::pair_hash(Some(h2), Some(hs1))),
        "{ctl_log}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Policy store") && report.contains("is below 3"),
        "{report}"
    );
}

/// Waits until the swap record lists `n` accepted swaps.
fn wait_accepted(record: &Path, n: usize) {
    let waiting = Instant::now();
    while std::fs::read_to_string(record).map_or(0, |t| t.matches("\"accepted\"").count()) < n {
        assert!(
            waiting.elapsed() < WATCHDOG,
            "the swaps were never accepted"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The record-edit attack under `--trust`: while the controller runs, the swap record's
/// newest accepted line is rewritten to name an older signed policy (t0, counter 1) that this
/// run never received, and t0 is put in the store under the name the line gives it; the
/// controller is then killed. The restarted controller does not believe the edited line (its
/// tag does not verify), refuses t0, and flies t2, the newest policy it truly accepted whose
/// line and file are intact. The highest counter accepted (4, t3's) then outlives the run:
/// a fresh run with t0 as its start policy is refused before it starts, until `controller
/// keys reset-counter` forgets it.
#[test]
fn an_edited_swap_record_cannot_make_a_restart_resume_a_policy_never_received() {
    let d = tmp("signed-record-edit");
    let (secret, public) = keys(&d.join("keys"));
    let pol = |seed: u32, counter: u64| {
        let raw = d.join(format!("tether-{seed}.raw"));
        init_policy("tether", seed, &raw);
        let f = d.join(format!("tether-{seed}.pol"));
        sign(&secret, &raw, &f, counter);
        f
    };
    let (t0, t1, t2, t3) = (pol(10, 1), pol(11, 2), pol(12, 3), pol(13, 4));
    let scenario = trusting("fault", &public, &d, "satellite = \"none\"\n");
    let out = d.join("o");
    let mut child = sil()
        .args(["run", "--mode", "realtime", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(&scenario)
        .arg("--tether-policy")
        .arg(&t1)
        .arg("--swap")
        .arg(format!("0.3:{}", t2.display()))
        .arg("--swap")
        .arg(format!("0.6:{}", t3.display()))
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let first = read_pid(&out.join("controller.pid"));
    let record = out.join("policy-swaps.jsonl");
    wait_accepted(&record, 2);
    let store = out.join("policy-store");
    let hash = |f: &Path| format!("{:08x}", policy_hash(f));
    let digest = |f: &Path| sha256_hex(f);
    let text = std::fs::read_to_string(&record).unwrap();
    let newest = text
        .lines()
        .rfind(|l| l.contains("\"accepted\""))
        .unwrap()
        .to_string();
    assert!(newest.contains(&digest(&t3)), "{newest}");
    let forged = newest
        .replace(&hash(&t3), &hash(&t0))
        .replace(&digest(&t3), &digest(&t0))
        .replace("\"counter\":4", "\"counter\":1");
    std::fs::write(&record, text.replace(&newest, &forged)).unwrap();
    std::fs::copy(&t0, store.join(store_name("tether", &t0))).unwrap();
    let st = std::process::Command::new("kill")
        .args(["-KILL", &first.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "the run did not complete: {summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    let ctl_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(
        ctl_log.contains("swap record: 1 line(s) of the swap record are not believed")
            && ctl_log.contains("its tag does not verify under this run's record key"),
        "{ctl_log}"
    );
    let events = summary["policy_store"].as_array().unwrap();
    let resumed: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["outcome"] == "resumed")
        .collect();
    assert_eq!(resumed.len(), 1, "{summary:#}");
    assert_eq!(resumed[0]["hash"], hash(&t2).as_str(), "{summary:#}");
    let t0_refused: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["outcome"] == "refused" && e["hash"] == hash(&t0).as_str())
        .collect();
    assert_eq!(t0_refused.len(), 1, "{summary:#}");
    assert!(
        t0_refused[0]["detail"]
            .as_str()
            .unwrap()
            .contains("is not that of a tether swap accepted in this run"),
        "{summary:#}"
    );
    // t0 never flew: the last rows fly t2.
    let col = policy_column(&out.join("trace.csv"));
    let h2 = policy_hash(&t2);
    assert_eq!(
        col.last().unwrap().1,
        format!("{:08x}", msgs::policy::pair_hash(Some(h2), None)),
        "{ctl_log}"
    );
    let h0 = format!(
        "{:08x}",
        msgs::policy::pair_hash(Some(policy_hash(&t0)), None)
    );
    assert!(col.iter().all(|(_, h)| *h != h0), "{ctl_log}");

    // A fresh run refuses t0 (counter 1) as its start policy: counter 4 was accepted.
    let state = d.join("keys").join("policy-signing.counters");
    let kept = std::fs::read_to_string(&state).unwrap();
    assert!(kept.contains("\ntether 4\n"), "{kept}");
    let fresh = |name: &str| {
        let mut cmd = sil();
        cmd.args(["run", "--duration", "1", "--quiet", "--out"])
            .arg(d.join(name))
            .arg("--scenario")
            .arg(&scenario)
            .arg("--tether-policy")
            .arg(&t0);
        output_within(cmd, WATCHDOG, "sil run (fresh)")
    };
    let o = fresh("fresh");
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("its signature counter 1 is below 4, the highest tether counter of key")
            && err.contains("refused as a rollback")
            && err.contains("controller keys reset-counter --trust"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&state).unwrap(), kept);
    // The explicit, logged reset; then t0 flies.
    let o = controller()
        .args(["keys", "reset-counter", "--slot", "tether", "--trust"])
        .arg(&public)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("tether slot reset from 4 to none"));
    let o = fresh("after-reset");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&state)
        .unwrap()
        .contains("\ntether 1\n"));
}
