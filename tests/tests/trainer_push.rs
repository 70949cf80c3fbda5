//! `trainer --push PREFIX` against a live SIL, across real processes: a realtime `sil run`
//! flies the shipped tether policy; a short `trainer tether --push` sends its new best
//! policies through the controller's swap service and prints the acknowledgements; a corrupt
//! file pushed next is refused and leaves the trained policy running. `summary.json`'s
//! `policy_swaps` lists both, and the trace's policy column changes exactly at the accepted
//! steps.
mod common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;
use msgs::policy::pair_hash;

const WATCHDOG: Duration = Duration::from_secs(240);

#[test]
fn a_training_pushes_its_best_policies_into_a_running_sil_and_a_corrupt_push_is_refused() {
    let d = tmp("trainer-push");
    let out = d.join("sil");
    let shipped = shipped_policy("tether.policy").unwrap();
    // The satellite level flies the shipped satellite policy, when there is one (the default).
    let satellite = shipped_policy("satellite.policy").map(|p| policy_hash(&p));
    let start_pair = format!("{:08x}", pair_hash(Some(policy_hash(&shipped)), satellite));
    // The trainer binary is built (if stale) before the realtime SIL starts its clock.
    drop(trainer());
    // Long enough for any training below; stopped with SIGTERM once the pushes are done.
    let mut run = sil()
        .args(["run", "--mode", "realtime", "--duration", "200", "--quiet"])
        .arg("--tether-policy")
        .arg(&shipped)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_file(&out.join("prefix"), WATCHDOG);
    let prefix = std::fs::read_to_string(out.join("prefix"))
        .unwrap()
        .trim()
        .to_string();
    // The controller serves swaps once it answers steps with its start policy in the trace.
    let start = Instant::now();
    while !std::fs::read_to_string(out.join("trace.csv"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .any(|l| l.ends_with(&format!(",{start_pair}")))
    {
        assert!(
            start.elapsed() < WATCHDOG,
            "the SIL never flew its start policies (pair hash {start_pair})"
        );
        assert!(
            run.try_wait().unwrap().is_none(),
            "sil ended before its trace showed the start policies (pair hash {start_pair})"
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    // A tiny training on a 3 s deployment: a few hundred steps, evaluations every 150.
    std::fs::write(
        d.join("short.toml"),
        "name = \"short\"\nduration = 3.0\nsettle_time = 1.0\n",
    )
    .unwrap();
    std::fs::write(
        d.join("tiny.toml"),
        format!(
            "seed = 11\ntotal_steps = 300\nwarmup_steps = 64\nreplay_capacity = 10000\n\
             checkpoint_every = 0\neval_every = 150\nscenario = {:?}\n[sac]\nhidden = [16, 16]\n\
             batch = 32\n[env]\nepisode_steps = 100\n",
            d.join("short.toml").display().to_string()
        ),
    )
    .unwrap();
    let mut t = trainer();
    t.args(["tether", "--quiet", "--config"])
        .arg(d.join("tiny.toml"))
        .arg("--out")
        .arg(d.join("train"))
        .args(["--push", &prefix])
        .env("RAYON_NUM_THREADS", "1");
    let o = output_within(t, WATCHDOG, "trainer tether --push");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let acks: Vec<&str> = err.lines().filter(|l| l.starts_with("push ")).collect();
    assert!(!acks.is_empty(), "no push was reported: {err}");
    assert!(
        acks.iter().all(|l| l.contains(": accepted, policy ")),
        "{acks:?}"
    );

    // A corrupt copy of the trained policy: refused, the trained one keeps flying.
    let good = d.join("best.policy");
    let mut x = trainer();
    x.arg("export")
        .arg(d.join("train/best.actor.json"))
        .arg("--out")
        .arg(&good);
    assert!(output_within(x, WATCHDOG, "trainer export")
        .status
        .success());
    let best_hash = format!("{:08x}", policy_hash(&good));
    let mut bytes = std::fs::read(&good).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x20;
    std::fs::write(d.join("corrupt.policy"), bytes).unwrap();
    let mut c = controller();
    c.args(["push-policy", "--prefix", &prefix])
        .arg(d.join("corrupt.policy"));
    let o = output_within(c, WATCHDOG, "controller push-policy");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a corrupt policy was accepted");
    assert!(err.contains("CRC-32 mismatch"), "{err}");

    // Stop the run; what it recorded is kept.
    let st = std::process::Command::new("kill")
        .args(["-TERM", &run.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    wait_or_kill(&mut run, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    let swaps = summary["policy_swaps"].as_array().unwrap();
    assert_eq!(swaps.len(), acks.len() + 1, "{swaps:#?}");
    let (accepted, rejected) = swaps.split_at(acks.len());
    for s in accepted {
        assert_eq!(s["outcome"], "accepted", "{s}");
        assert_eq!(s["role"], "tether", "{s}");
        assert_eq!(s["source"], format!("pushed to {prefix}/policy"));
    }
    assert_eq!(accepted.last().unwrap()["hash"], best_hash.as_str());
    let r = &rejected[0];
    assert_eq!(r["outcome"], "rejected");
    assert!(
        r["reason"].as_str().unwrap().contains("CRC-32 mismatch"),
        "{r}"
    );
    // The trace: the start pair, then a change exactly at each accepted step, none after the
    // refused one; the last rows fly the trained best policy.
    let col = policy_column(&out.join("trace.csv"));
    assert!(col.iter().enumerate().all(|(k, (s, _))| *s == k as u64));
    assert_eq!(col[0].1, start_pair);
    let changes: Vec<u64> = col
        .windows(2)
        .filter(|w| w[0].1 != w[1].1)
        .map(|w| w[1].0)
        .collect();
    let accepted_steps: Vec<u64> = accepted
        .iter()
        .map(|s| s["at_step"].as_u64().unwrap())
        .collect();
    // Two pushes of the same policy in a row do not change the column.
    assert!(
        changes.iter().all(|k| accepted_steps.contains(k)),
        "{changes:?} {accepted_steps:?}"
    );
    let best_pair = format!(
        "{:08x}",
        pair_hash(
            Some(u32::from_str_radix(&best_hash, 16).unwrap()),
            satellite
        )
    );
    assert_eq!(col.last().unwrap().1, best_pair);
    assert!(r["at_step"].as_u64().unwrap() > *accepted_steps.last().unwrap());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Policy swaps"), "{report}");
}
