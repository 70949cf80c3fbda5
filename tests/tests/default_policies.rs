//! `sil run` flies the shipped policies by default: `policies/tether.policy` (and
//! `policies/satellite.policy` once one is shipped), from the checkout around the current
//! folder, or outside any checkout (an installed binary) the copies built into the binary;
//! `--pd-only` flies the baseline; a missing default is skipped with one line and the verdict
//! says PD alone flew; a bad one is refused before anything starts.
mod common;

use std::path::Path;
use std::time::Duration;

use common::*;
use msgs::policy::pair_hash;
use serde_json::Value;

const WATCHDOG: Duration = Duration::from_secs(120);

fn tether_length_error(summary: &Value) -> f64 {
    summary["report"]["tether_length_error"]["ss_max_abs"]
        .as_f64()
        .unwrap()
}

#[test]
fn the_default_run_flies_the_shipped_tether_policy_and_beats_pd_on_tether_length() {
    let tether = shipped_policy("tether.policy").expect("policies/tether.policy is shipped");
    let th = policy_hash(&tether);
    let sh = shipped_policy("satellite.policy").map(|p| policy_hash(&p));
    let d = tmp("defaults");
    // The README's command: the 100 s deployment, no flags.
    let mut cmd = sil();
    cmd.arg("run").arg("--out").arg(d.join("default"));
    let o = output_within(cmd, WATCHDOG, "sil run");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains(&format!(
            "policies: tether policies/tether.policy {th:08x} (default)"
        )) || stdout.contains(&format!("{th:08x} (default)")),
        "{stdout}"
    );
    if sh.is_none() {
        // Exactly one line says the satellite level flies PD, and it is not an error.
        let lines: Vec<&str> = stderr
            .lines()
            .filter(|l| l.contains("no satellite policy at"))
            .collect();
        assert_eq!(lines.len(), 1, "{stderr}");
        assert!(lines[0].contains("fly PD alone"), "{stderr}");
    }
    let summary = json(&d.join("default/summary.json"));
    let p = &summary["policies"];
    assert_eq!(p["pd_only"], false);
    assert_eq!(p["tether"]["hash"], format!("{th:08x}"));
    assert_eq!(p["tether"]["source"], "default");
    assert!(p["tether"]["file"]
        .as_str()
        .unwrap()
        .ends_with("policies/tether.policy"));
    match sh {
        Some(h) => assert_eq!(p["satellite"]["hash"], format!("{h:08x}")),
        None => assert_eq!(p["satellite"], Value::Null),
    }
    let pair = format!("{:08x}", pair_hash(Some(th), sh));
    assert_eq!(p["trace_policy_at_start"], pair);
    // Every step of the trace was flown by that pair.
    let col = policy_column(&d.join("default/trace.csv"));
    assert_eq!(col.len(), 10_001);
    assert!(col.iter().all(|(_, h)| *h == pair), "{:?}", &col[..2]);
    let report = std::fs::read_to_string(d.join("default/report.md")).unwrap();
    assert!(report.contains("## Policies"), "{report}");
    assert!(report.contains(&format!("{th:08x} | default")), "{report}");

    // The baseline on the same scenario.
    let mut cmd = sil();
    cmd.args(["run", "--pd-only", "--quiet", "--out"])
        .arg(d.join("pd"));
    let o = output_within(cmd, WATCHDOG, "sil run --pd-only");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pd = json(&d.join("pd/summary.json"));
    assert_eq!(pd["policies"]["pd_only"], true);
    assert_eq!(pd["policies"]["tether"], Value::Null);
    assert!(policy_column(&d.join("pd/trace.csv"))
        .iter()
        .all(|(_, h)| h == "00000000"));
    let (sac, base) = (tether_length_error(&summary), tether_length_error(&pd));
    eprintln!("tether length error for t >= 10 s: PD + SAC {sac:.4} m, PD {base:.4} m");
    assert!(
        sac < 0.5 * base,
        "the shipped tether policy does not beat PD clearly: {sac} m vs {base} m"
    );
}

fn run_with_policy_dir(dir: &Path, out: &Path) -> std::process::Output {
    let mut cmd = sil();
    cmd.args(["run", "--duration", "2", "--scenario"])
        .arg(scenario("brief"))
        .arg("--policy-dir")
        .arg(dir)
        .arg("--out")
        .arg(out);
    output_within(cmd, WATCHDOG, "sil run --policy-dir")
}

#[test]
fn missing_default_policies_are_skipped_with_a_line_and_a_bad_one_is_refused() {
    let d = tmp("policy-dir");
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    // Neither default exists: both levels fly PD, one line each, and the run passes, with a
    // verdict that says it was PD's pass.
    let o = run_with_policy_dir(&empty, &d.join("none"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stdout.lines().any(|l| l.starts_with(
            "  PASSED (PD alone flew the reels and the thrusters: no default tether or \
             satellite policy was found); files in "
        )),
        "{stdout}"
    );
    for role in ["tether", "satellite"] {
        assert_eq!(
            stderr
                .lines()
                .filter(|l| l.starts_with(&format!("sil: no {role} policy at")))
                .count(),
            1,
            "{stderr}"
        );
    }
    let s = json(&d.join("none/summary.json"));
    assert_eq!(s["policies"]["tether"], Value::Null);
    assert_eq!(s["policies"]["satellite"], Value::Null);
    assert_eq!(s["policies"]["notes"].as_array().unwrap().len(), 2);
    assert!(policy_column(&d.join("none/trace.csv"))
        .iter()
        .all(|(_, h)| h == "00000000"));

    // A corrupt default is an error before anything starts (exit 2), naming the file.
    let bad = d.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    let mut bytes = std::fs::read(shipped_policy("tether.policy").unwrap()).unwrap();
    bytes[100] ^= 0x01;
    std::fs::write(bad.join("tether.policy"), bytes).unwrap();
    let o = run_with_policy_dir(&bad, &d.join("bad-run"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("the default tether policy")
            && stderr.contains("bad/tether.policy")
            && stderr.contains("is not a valid tether policy: policy rejected: CRC-32 mismatch")
            && stderr.contains("--pd-only"),
        "{stderr}"
    );
    assert!(!d.join("bad-run/trace.csv").exists(), "nothing was started");

    // A satellite policy where the tether one belongs is refused for its role.
    let wrong = d.join("wrong");
    std::fs::create_dir_all(&wrong).unwrap();
    init_policy("satellite", 5, &wrong.join("tether.policy"));
    let o = run_with_policy_dir(&wrong, &d.join("wrong-run"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("is not a valid tether policy"), "{stderr}");
}

/// `sil run` with no flags, in `cwd`, for 2 s into `out`.
fn run_in(cwd: &Path, out: &Path) -> std::process::Output {
    let mut cmd = sil();
    cmd.args(["run", "--duration", "2", "--out"])
        .arg(out)
        .current_dir(cwd);
    output_within(cmd, WATCHDOG, "sil run")
}

#[test]
fn a_copied_checkout_flies_its_own_files_and_outside_one_the_built_in_copies_fly() {
    let d = tmp("copied-checkout").canonicalize().unwrap();
    // A checkout elsewhere: a workspace Cargo.toml, its own policies and scenario; the run
    // starts two folders below its root.
    let root = d.join("checkout");
    let cwd = root.join("work/deeper");
    std::fs::create_dir_all(&cwd).unwrap();
    std::fs::create_dir_all(root.join("policies")).unwrap();
    std::fs::create_dir_all(root.join("scenarios")).unwrap();
    std::fs::write(root.join("Cargo.toml"), "[workspace]\nmembers = []\n").unwrap();
    let tether = root.join("policies/tether.policy");
    let satellite = root.join("policies/satellite.policy");
    init_policy("tether", 11, &tether);
    init_policy("satellite", 12, &satellite);
    let (th, sh) = (policy_hash(&tether), policy_hash(&satellite));
    for (name, shipped) in [("tether.policy", th), ("satellite.policy", sh)] {
        if let Some(p) = shipped_policy(name) {
            assert_ne!(policy_hash(&p), shipped, "the copy's {name} must differ");
        }
    }
    let shipped_scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/deployment.toml");
    let text = std::fs::read_to_string(shipped_scenario).unwrap();
    assert!(text.contains("name = \"deployment\""));
    std::fs::write(
        root.join("scenarios/deployment.toml"),
        text.replace("name = \"deployment\"", "name = \"copied deployment\""),
    )
    .unwrap();

    let o = run_in(&cwd, &d.join("run"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // The first lines name each file absolutely, with its hash.
    let first: Vec<&str> = stderr.lines().take(2).collect();
    assert_eq!(
        first,
        [
            format!(
                "sil: tether policy {} hash {th:08x} (default)",
                tether.display()
            ),
            format!(
                "sil: satellite policy {} hash {sh:08x} (default)",
                satellite.display()
            ),
        ],
        "{stderr}"
    );
    let s = json(&d.join("run/summary.json"));
    assert_eq!(s["scenario"], "copied deployment");
    let p = &s["policies"];
    assert_eq!(p["tether"]["file"], tether.display().to_string());
    assert_eq!(p["tether"]["hash"], format!("{th:08x}"));
    assert_eq!(p["satellite"]["file"], satellite.display().to_string());
    assert_eq!(p["satellite"]["hash"], format!("{sh:08x}"));
    let pair = format!("{:08x}", pair_hash(Some(th), Some(sh)));
    assert!(policy_column(&d.join("run/trace.csv"))
        .iter()
        .all(|(_, h)| *h == pair));

    // Outside any checkout (as an installed binary runs): the shipped policies built into
    // the binaries fly, named by hash, from files written into the cache folder; the scenario
    // is the built-in deployment, with one line saying so.
    let outside = d.join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    let cache = d.join("cache");
    let mut cmd = sil();
    cmd.args(["run", "--duration", "2", "--out"])
        .arg(d.join("run-outside"))
        .current_dir(&outside)
        .env("XDG_CACHE_HOME", &cache);
    let o = output_within(cmd, WATCHDOG, "sil run");
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stdout.lines().any(|l| l.starts_with("  PASSED; files in ")),
        "{stdout}"
    );
    let not_inside = format!("{} is not inside a ttfs checkout", outside.display());
    let notes: Vec<&str> = stderr.lines().filter(|l| l.contains(&not_inside)).collect();
    assert_eq!(notes.len(), 1, "{stderr}");
    assert!(
        notes[0].contains("no default scenarios/deployment.toml")
            && notes[0].contains("--scenario FILE"),
        "{stderr}"
    );
    let s = json(&d.join("run-outside/summary.json"));
    assert_eq!(s["scenario"], "deployment (built-in)");
    let mut hashes = Vec::new();
    for role in ["tether", "satellite"] {
        let shipped = shipped_policy(&format!("{role}.policy")).unwrap();
        let h = policy_hash(&shipped);
        let file = cache
            .canonicalize()
            .unwrap()
            .join(format!("ttfs/policies/{role}-{h:08x}.policy"));
        assert_eq!(
            std::fs::read(&file).unwrap(),
            std::fs::read(&shipped).unwrap(),
            "the built-in {role} policy is the shipped one"
        );
        let p = &s["policies"][role];
        assert_eq!(p["hash"], format!("{h:08x}"), "{p:#}");
        assert_eq!(p["source"], "built-in", "{p:#}");
        assert_eq!(p["file"], file.display().to_string(), "{p:#}");
        let line = format!(
            "sil: {role} policy {} hash {h:08x} (built-in)",
            file.display()
        );
        assert!(stderr.lines().any(|l| l == line), "{line}\n{stderr}");
        hashes.push(h);
    }
    let pair = format!("{:08x}", pair_hash(Some(hashes[0]), Some(hashes[1])));
    assert!(policy_column(&d.join("run-outside/trace.csv"))
        .iter()
        .all(|(_, h)| *h == pair));
}

/// Every shipped policy file, its hash, and the commands that trained and exported it, as
/// docs/training.md gives them (run from the checkout, after `cargo build --release -p trainer`).
/// Training costs minutes, so the test does not train: it pins the files' hashes to the ones
/// those commands printed when the files were shipped, and checks that docs/training.md gives
/// each file's commands with that hash beside the export. A change of the simulation's bits
/// moves what the commands train (docs/training.md, "The shipped policies, again", says which
/// file the commands of today's binaries still give); a file shipped again moves its pin here.
const SHIPPED: [(&str, &str, &str, &str); 4] = [
    (
        "tether.policy",
        "fbb4e645",
        "RAYON_NUM_THREADS=1 target/release/trainer tether --out runs/tether --seed 1",
        "target/release/trainer export runs/tether/best.actor.json --out policies/tether.policy",
    ),
    (
        "satellite.policy",
        "c1cb8d00",
        "RAYON_NUM_THREADS=1 target/release/trainer satellite --config \
         trainer/configs/dispersed-satellite-settled-peak-32.toml --dispersion \
         campaigns/training.toml --out runs/sat --seed 1 --tether-policy policies/tether.policy",
        "target/release/trainer export runs/sat/best.actor.json --out policies/satellite.policy",
    ),
    (
        "residual/satellite.policy",
        "f25c9c79",
        "RAYON_NUM_THREADS=1 target/release/trainer satellite --config \
         trainer/configs/dispersed-satellite-residual-scheduled.toml --dispersion \
         campaigns/training.toml --out runs/sat-residual --seed 1 --tether-policy \
         policies/tether.policy",
        "target/release/trainer export runs/sat-residual/best.actor.json --out \
         policies/residual/satellite.policy",
    ),
    (
        "tether-reel/tether.policy",
        "039ea481",
        "RAYON_NUM_THREADS=1 target/release/trainer tether --config \
         trainer/configs/tether-reel-tension-early.toml --dispersion campaigns/training.toml \
         --out runs/tether-early-disp-s1 --seed 1",
        "target/release/trainer export runs/tether-early-disp-s1/evals/step-45658.actor.json \
         --out policies/tether-reel/tether.policy",
    ),
];

/// The hash (`Spec::hash`) of campaigns/training.toml and its base scenario when the shipped
/// satellite policy was trained.
const TRAINING_SPEC_HASH: &str = "74b6a533133f8e4b";

/// The text with shell line continuations joined and every run of blanks one space.
fn one_line(text: &str) -> String {
    text.replace("\\\n", " ")
        .split(' ')
        .filter(|w| !w.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn every_shipped_policy_has_its_pinned_hash_and_its_documented_commands() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let doc = std::fs::read_to_string(root.join("docs/training.md")).unwrap();
    let doc_lines: Vec<String> = one_line(&doc).lines().map(one_line).collect();
    for (file, hash, train, export) in SHIPPED {
        let path = shipped_policy(file).unwrap_or_else(|| panic!("policies/{file} is shipped"));
        assert_eq!(
            format!("{:08x}", policy_hash(&path)),
            hash,
            "policies/{file}: not the file `{train}` then `{export}` gave; train it again with \
             them and pin the hash they print, or say in docs/training.md why it moved"
        );
        assert!(
            doc_lines.iter().any(|l| l.starts_with(train)),
            "docs/training.md does not give `{train}` for policies/{file}"
        );
        let line = format!("{export} # {hash}");
        assert!(
            doc_lines.contains(&line),
            "docs/training.md does not give `{line}`"
        );
    }
    // A satellite file's provenance names its config by a hash that takes in the training
    // spec's text, comments and arms too, and its base scenario's: an edit of either moves the
    // hash the satellite commands export, weights unchanged. c1cb8d00 came from this text.
    let train = campaign::Spec::load_dispersion(&root.join("campaigns/training.toml")).unwrap();
    assert_eq!(
        format!("{:016x}", train.hash),
        TRAINING_SPEC_HASH,
        "campaigns/training.toml or its base scenario changed: the satellite commands of \
         docs/training.md now export files other than the shipped ones; train them again and \
         ship their output with its hash, or undo the edit"
    );
    // The residual's campaign arms name the shipped residual file's hash as their base's.
    for spec in ["dispersed.toml", "training.toml", "faults.toml"] {
        let text = std::fs::read_to_string(root.join("campaigns").join(spec)).unwrap();
        assert!(
            text.contains(&format!("policy = \"{}\"", SHIPPED[2].1)),
            "campaigns/{spec}"
        );
    }
}
