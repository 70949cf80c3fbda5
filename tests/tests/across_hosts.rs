//! Runs across two hosts: the plant's side (`sil run --remote`) in one network namespace, the
//! controller's side (`sil run-controller`) in another, joined by a veth pair, each with its
//! own iceoryx2 domain (TTFS_IOX2_DOMAIN), so nothing but the link joins them.
//!
//! The namespaces need root and iproute2. Without them the tests say which, in one line, and
//! pass as skipped, unless TTFS_REQUIRE_NETNS=1 or TTFS_REQUIRE_ALL=1 (both set by .ci/run),
//! where a skip is a failure.
mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use common::*;

const WATCHDOG: Duration = Duration::from_secs(180);
const PLANT_ADDR: &str = "10.77.0.1";
const CONTROLLER_ADDR: &str = "10.77.0.2";

/// Two network namespaces joined by a veth pair; removed when dropped (a failing test too).
struct Hosts {
    plant_ns: String,
    controller_ns: String,
    controller_dev: String,
    tag: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("`ip` cannot run: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

impl Hosts {
    /// The two hosts, or `None` (after saying why) where namespaces cannot be made.
    fn make(name: &str) -> Option<Hosts> {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}{n}", std::process::id() % 100_000);
        let hosts = Hosts {
            plant_ns: format!("ttfs-{id}-{name}-plant"),
            controller_ns: format!("ttfs-{id}-{name}-ctrl"),
            controller_dev: format!("tc{id}"),
            tag: format!("{id}-{name}"),
        };
        if let Err(e) = Command::new("ip").arg("-V").output() {
            drop(hosts);
            xtask::skip(
                file!(),
                &format!(
                    "`ip` cannot be run ({e}), so no network namespaces can be made; install \
                     iproute2 with `apt-get install iproute2`"
                ),
                &["TTFS_REQUIRE_NETNS"],
            );
            return None;
        }
        let plant_dev = format!("tp{id}");
        let made = (|| {
            ip(&["netns", "add", &hosts.plant_ns])?;
            ip(&["netns", "add", &hosts.controller_ns])?;
            ip(&[
                "link",
                "add",
                &plant_dev,
                "netns",
                &hosts.plant_ns,
                "type",
                "veth",
                "peer",
                "name",
                &hosts.controller_dev,
                "netns",
                &hosts.controller_ns,
            ])?;
            for (ns, dev, addr) in [
                (&hosts.plant_ns, &plant_dev, PLANT_ADDR),
                (&hosts.controller_ns, &hosts.controller_dev, CONTROLLER_ADDR),
            ] {
                ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
                ip(&["-n", ns, "link", "set", dev, "up"])?;
                ip(&["-n", ns, "link", "set", "lo", "up"])?;
            }
            Ok::<(), String>(())
        })();
        match made {
            Ok(()) => Some(hosts),
            Err(why) => {
                drop(hosts);
                xtask::skip(
                    file!(),
                    &format!(
                        "network namespaces cannot be made here ({why}); making them needs \
                         root: run the tests as root"
                    ),
                    &["TTFS_REQUIRE_NETNS"],
                );
                None
            }
        }
    }

    /// `bin args` on the plant's host (`plant`) or the controller's, in its own iceoryx2
    /// domain.
    fn on(&self, plant: bool, bin: &Path) -> Command {
        let (ns, side) = if plant {
            (&self.plant_ns, "p")
        } else {
            (&self.controller_ns, "c")
        };
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns])
            .arg("env")
            .arg(format!("TTFS_IOX2_DOMAIN=t{}{side}", self.tag))
            .arg(bin);
        c
    }

    /// Takes the controller's end of the link down (`false`) or up.
    fn link(&self, up: bool) {
        ip(&[
            "-n",
            &self.controller_ns,
            "link",
            "set",
            &self.controller_dev,
            if up { "up" } else { "down" },
        ])
        .unwrap();
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Removing a namespace removes its end of the veth pair, and so the pair.
        for ns in [&self.plant_ns, &self.controller_ns] {
            let _ = ip(&["netns", "del", ns]);
        }
        for side in ["p", "c"] {
            let _ = std::fs::remove_dir_all(format!("/tmp/iceoryx2-t{}{side}", self.tag));
        }
    }
}

fn sil_bin() -> PathBuf {
    let _ = sil();
    ensure_gateway();
    bin_dir().join("sil")
}

/// Starts `sil run --remote` on the plant's host (a tcp/ link with the test's link key).
fn plant_side(h: &Hosts, endpoint: &str, out: &Path, extra: &[&str]) -> Child {
    let mut c = h.on(true, &sil_bin());
    c.args(["run", "--remote", endpoint, "--quiet", "--out"])
        .arg(out)
        .args(link_key_args(endpoint))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c.spawn().unwrap()
}

/// Starts `sil run-controller --connect` on the controller's host (with the same key).
fn controller_side(h: &Hosts, endpoint: &str, out: &Path, extra: &[&str]) -> Child {
    let mut c = h.on(false, &sil_bin());
    c.args(["run-controller", "--connect", endpoint, "--quiet", "--out"])
        .arg(out)
        .args(link_key_args(endpoint))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c.spawn().unwrap()
}

fn stderr_of(c: &mut Child) -> String {
    let mut s = String::new();
    if let Some(mut e) = c.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut s);
    }
    s
}

/// Waits for both sides; panics with their logs when either failed.
fn finish(mut plant: Child, mut ctrl: Child, out: &Path, ctrl_out: &Path) -> serde_json::Value {
    let p = wait_or_kill(&mut plant, WATCHDOG, "sil run --remote");
    let c = wait_or_kill(&mut ctrl, WATCHDOG, "sil run-controller");
    let logs = |o: &Path| {
        [
            "gateway.log",
            "controller.log",
            "plant.log",
            "summary.json",
            "controller-host.json",
        ]
        .iter()
        .map(|f| {
            format!(
                "--- {f}\n{}",
                std::fs::read_to_string(o.join(f)).unwrap_or_default()
            )
        })
        .collect::<String>()
    };
    assert!(
        p.success() && c.success(),
        "plant side {p}, controller side {c}\n{}\n{}\n=== plant host\n{}\n=== controller host\n{}",
        stderr_of(&mut plant),
        stderr_of(&mut ctrl),
        logs(out),
        logs(ctrl_out)
    );
    json(&out.join("summary.json"))
}

fn simulate(scenario: &Path, out: &Path) -> Vec<u8> {
    let mut sim = plant_sim();
    sim.args(["simulate", "--out"])
        .arg(out)
        .arg("--scenario")
        .arg(scenario);
    let s = output_within(sim, WATCHDOG, "plant-sim simulate");
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    std::fs::read(out.join("trace.csv")).unwrap()
}

fn endpoint(proto: &str) -> String {
    format!("{proto}/{PLANT_ADDR}:7447")
}

#[test]
fn a_lockstep_run_across_two_hosts_equals_simulate_byte_for_byte() {
    let Some(h) = Hosts::make("lock") else {
        return;
    };
    let dir = tmp("across-lock");
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let scen = scenario("across");
    let scen = scen.to_str().unwrap();
    let plant = plant_side(&h, &ep, &out, &["--scenario", scen]);
    // The controller's host takes the same prefix as the plant's: only separate iceoryx2
    // domains let both hold a publisher of <prefix>/state (the plant, and the gateway in the
    // plant's place).
    wait_for_file(&out.join("prefix"), WATCHDOG);
    let prefix = std::fs::read_to_string(out.join("prefix")).unwrap();
    let ctrl = controller_side(
        &h,
        &ep,
        &ctrl_out,
        &["--prefix", prefix.trim(), "--scenario", scen],
    );
    let summary = finish(plant, ctrl, &out, &ctrl_out);

    let a = std::fs::read(out.join("trace.csv")).unwrap();
    let b = simulate(Path::new(scen), &dir.join("sim"));
    assert!(
        a == b,
        "the trace across hosts differs from simulate's ({} vs {} bytes)",
        a.len(),
        b.len()
    );
    assert_eq!(summary["steps"], 2001, "{summary:#}");
    let link = &summary["link"];
    assert_eq!(link["tls"], false, "{link:#}");
    assert_eq!(link["messages_lost"], 0, "{link:#}");
    assert_eq!(link["commands_received"], 2001, "{link:#}");
    // Each step's state once; the lockstep plant's republications (after 100 ms without an
    // answer, on a loaded host) apart, as many as the plant counts.
    assert_eq!(link["states_sent"], 2001, "{link:#}");
    assert_eq!(
        link["states_republished"], summary["republished_states"],
        "{summary:#}"
    );
    assert!(
        link["round_trip_us"]["count"].as_u64().unwrap() >= 2001,
        "{link:#}"
    );
    let host = json(&ctrl_out.join("controller-host.json"));
    assert_eq!(host["joined"], prefix.trim(), "{host:#}");
}

/// Lines of timing.csv: (step, applied).
fn applied(out: &Path) -> Vec<(u64, String)> {
    std::fs::read_to_string(out.join("timing.csv"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.first()?.parse().ok()?, f.last()?.to_string()))
        })
        .collect()
}

/// After the last safe command of a 1001-step run whose gap came after step 200, the
/// commands are answered again to the end: most steps (a loaded host may hold a late answer
/// now and then, the last step's too), and at least 20 of them. How long the gap lasts is
/// the host's (one restart on the 2-core host flew its last safe command at step 836), so no
/// more is asked than that the link carries again.
fn answered_after_the_gap(rows: &[(u64, String)]) {
    let last_safe = rows.iter().rposition(|(_, a)| a == "safe").unwrap();
    let after = &rows[last_safe + 1..];
    let answered = after.iter().filter(|(_, a)| a == "answer").count();
    assert!(
        answered * 2 > after.len() && after.len() >= 20,
        "{answered} of the {} steps after the gap answered: {:?}",
        after.len(),
        &rows[last_safe..]
    );
}

/// Waits (under the watchdog) until the plant's gateway has received `n` commands.
fn wait_for_commands(out: &Path, n: u64) {
    let start = Instant::now();
    while link_count(out, "commands_received") < n {
        assert!(start.elapsed() < WATCHDOG, "the run never started");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_realtime_run_across_two_hosts_passes_and_reports_the_link_round_trip() {
    let Some(h) = Hosts::make("rt") else {
        return;
    };
    let dir = tmp("across-rt");
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let plant = plant_side(&h, &ep, &out, &["--mode", "realtime", "--duration", "10"]);
    let ctrl = controller_side(&h, &ep, &ctrl_out, &[]);
    let summary = finish(plant, ctrl, &out, &ctrl_out);
    assert_eq!(summary["passed"], true, "{summary:#}");
    assert_eq!(summary["steps"], 1001, "{summary:#}");
    let link = &summary["link"];
    for k in ["round_trip_us", "plant_round_trip_us"] {
        let p99 = link[k]["p99"].as_f64().unwrap_or(0.0);
        assert!(p99 > 0.0, "{k} has no p99: {link:#}");
    }
    assert!(link["messages_lost"].is_u64(), "{link:#}");
    let timing = json(&out.join("timing.json"));
    assert!(
        timing["link_round_trip_us"]["count"].as_u64().unwrap() > 900,
        "{timing:#}"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## Link") && md.contains("| link_round_trip_us |"),
        "{md}"
    );
}

#[test]
fn a_cut_link_gives_the_safe_command_and_the_run_completes_with_the_gap_counted() {
    let Some(h) = Hosts::make("cut") else {
        return;
    };
    let dir = tmp("across-cut");
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let scen = scenario("link-cut");
    let scen = scen.to_str().unwrap();
    let plant = plant_side(&h, &ep, &out, &["--mode", "realtime", "--scenario", scen]);
    let ctrl = controller_side(&h, &ep, &ctrl_out, &["--scenario", scen]);
    // Cut once the run flies (not a timing assertion: any moment well inside the run).
    wait_for_commands(&out, 200);
    h.link(false);
    std::thread::sleep(Duration::from_secs(2));
    h.link(true);
    let summary = finish(plant, ctrl, &out, &ctrl_out);
    assert_eq!(summary["steps"], 1001, "the run completed: {summary:#}");
    let rows = applied(&out);
    let first_safe = rows
        .iter()
        .position(|(_, a)| a == "safe")
        .unwrap_or_else(|| panic!("no safe command during the cut: {summary:#}"));
    // The safe command came after the scenario's 5 silent periods, not later.
    let last_answer = rows[..first_safe]
        .iter()
        .rposition(|(_, a)| a == "answer")
        .unwrap();
    assert_eq!(
        first_safe - last_answer,
        5,
        "{:?}",
        &rows[last_answer..=first_safe]
    );
    // The controller's side took over again.
    answered_after_the_gap(&rows);
    let link = &summary["link"];
    assert!(link["disconnects"].as_u64().unwrap() >= 1, "{link:#}");
    assert_eq!(link["disconnects"], link["reconnects"], "{link:#}");
    let gap = &link["gaps"][0];
    assert!(
        gap["back_at_s"].as_f64().unwrap() > gap["lost_at_s"].as_f64().unwrap(),
        "{link:#}"
    );
    assert!(
        link["longest_silence_s"].as_f64().unwrap() >= 1.0,
        "{link:#}"
    );
}

#[test]
fn a_peer_without_the_runs_certificate_is_refused_and_counted() {
    let Some(h) = Hosts::make("tls") else {
        return;
    };
    let dir = tmp("across-tls");
    let certs = |name: &str| {
        let mut c = Command::new(bin_dir().join("ttfs-gateway"));
        c.args(["certs", "--host", PLANT_ADDR, "--out"])
            .arg(dir.join(name));
        let o = output_within(c, WATCHDOG, "ttfs-gateway certs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let _ = sil_bin();
    certs("run");
    certs("other");
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tls");
    let tls = |name: &str, side: &str| dir.join(name).join(side).display().to_string();
    let scen = scenario("brief");
    let scen = scen.to_str().unwrap();
    let plant = plant_side(
        &h,
        &ep,
        &out,
        &["--scenario", scen, "--tls", &tls("run", "plant")],
    );
    // A controller's host with a certificate of another CA: refused during the handshake.
    let wrong_out = dir.join("wrong-host");
    let mut wrong = controller_side(&h, &ep, &wrong_out, &["--tls", &tls("other", "controller")]);
    let start = Instant::now();
    while std::fs::read_to_string(out.join("link.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["refused_peers"].as_u64())
        .unwrap_or(0)
        == 0
    {
        assert!(
            start.elapsed() < WATCHDOG,
            "the wrong peer was never refused"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = Command::new("kill")
        .args(["-TERM", &wrong.id().to_string()])
        .status();
    let _ = wait_or_kill(&mut wrong, WATCHDOG, "the wrong controller host");
    let wrong_host = json(&wrong_out.join("controller-host.json"));
    assert!(wrong_host["joined"].is_null(), "{wrong_host:#}");
    // Its controller was never started: no run was joined.
    assert_eq!(
        wrong_host["controller_exits"],
        serde_json::json!([]),
        "{wrong_host:#}"
    );
    assert!(!wrong_out.join("controller.log").exists());
    // The right certificate: the run flies, over mutual TLS, as simulate does.
    let ctrl = controller_side(
        &h,
        &ep,
        &ctrl_out,
        &["--scenario", scen, "--tls", &tls("run", "controller")],
    );
    let summary = finish(plant, ctrl, &out, &ctrl_out);
    let link = &summary["link"];
    assert_eq!(link["tls"], true, "{link:#}");
    assert!(link["refused_peers"].as_u64().unwrap() >= 1, "{link:#}");
    let a = std::fs::read(out.join("trace.csv")).unwrap();
    let b = simulate(Path::new(scen), &dir.join("sim"));
    assert!(a == b, "the trace over TLS differs from simulate's");
}

/// A realtime run in which the gateway of one host (`plant`: the plant's) is killed once the
/// run flies; returns the plant host's summary, the controller host's controller-host.json
/// and the plant host's run folder (`None`: no namespaces here).
fn kill_a_gateway(
    name: &str,
    plant: bool,
) -> Option<(serde_json::Value, serde_json::Value, PathBuf)> {
    let h = Hosts::make(name)?;
    let dir = tmp(&format!("across-{name}"));
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let scen = scenario("link-cut");
    let scen = scen.to_str().unwrap();
    let p = plant_side(&h, &ep, &out, &["--mode", "realtime", "--scenario", scen]);
    let c = controller_side(&h, &ep, &ctrl_out, &["--scenario", scen]);
    wait_for_commands(&out, 200);
    // As a crash would end it: no chance to close its session or its ports.
    let pid_file = if plant { &out } else { &ctrl_out }.join("gateway.pid");
    let pid = std::fs::read_to_string(pid_file).unwrap();
    let killed = Command::new("kill")
        .args(["-KILL", pid.trim()])
        .status()
        .unwrap();
    assert!(killed.success(), "kill -KILL {}", pid.trim());
    let summary = finish(p, c, &out, &ctrl_out);
    assert_eq!(summary["steps"], 1001, "the run completed: {summary:#}");
    let rows = applied(&out);
    let first_safe = rows
        .iter()
        .position(|(_, a)| a == "safe")
        .unwrap_or_else(|| panic!("no safe command while the gateway was down: {summary:#}"));
    // The restarted gateway carried the commands again.
    answered_after_the_gap(&rows[first_safe..]);
    let host = json(&ctrl_out.join("controller-host.json"));
    let exits = if plant {
        &summary["link"]["gateway_exits"]
    } else {
        &host["gateway_exits"]
    };
    let exits = exits.as_array().unwrap();
    assert_eq!(exits.len(), 2, "the killed one and the last: {exits:?}");
    assert_eq!(exits[0]["status"], "killed by signal 9", "{exits:?}");
    assert_eq!(
        exits[0]["pid"].as_u64().unwrap(),
        pid.trim().parse::<u64>().unwrap()
    );
    assert_eq!(exits[1]["status"], "exit code 0", "{exits:?}");
    Some((summary, host, out))
}

#[test]
fn a_plant_gateway_that_dies_is_restarted_and_the_run_completes() {
    let Some((summary, host, out)) = kill_a_gateway("gwplant", true) else {
        return;
    };
    let link = &summary["link"];
    assert_eq!(link["gateway_restarts"], 1, "{link:#}");
    assert_eq!(link["starts"], 2, "{link:#}");
    assert_eq!(host["gateway_restarts"], 0, "{host:#}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| gateway_restarts | 1 |"), "{md}");
}

#[test]
fn a_controller_gateway_that_dies_is_restarted_and_the_run_completes() {
    let Some((summary, host, _)) = kill_a_gateway("gwctrl", false) else {
        return;
    };
    assert_eq!(host["gateway_restarts"], 1, "{host:#}");
    assert_eq!(host["passed"], true, "{host:#}");
    // The plant's host saw the controller's gateway go and come back.
    let link = &summary["link"];
    assert_eq!(link["gateway_restarts"], 0, "{link:#}");
    assert!(link["disconnects"].as_u64().unwrap() >= 1, "{link:#}");
    assert_eq!(link["disconnects"], link["reconnects"], "{link:#}");
}

/// `controller keys init` in `dir`: (the secret key's 32 bytes, the public key file).
fn signing_key(dir: &Path) -> ([u8; 32], PathBuf) {
    let o = controller()
        .args(["keys", "init", "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // `ttfs-policy-key ed25519 KIND HEX`
    let text = std::fs::read_to_string(dir.join("policy-signing.key")).unwrap();
    let hex = text.split_whitespace().last().unwrap();
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap();
    }
    (k, dir.join("policy-signing.pub"))
}

#[test]
fn policy_pushes_from_the_plants_host_are_validated_by_the_controller_across_the_link() {
    use msgs::policy::{sign, Role};
    let Some(h) = Hosts::make("push") else {
        return;
    };
    let dir = tmp("across-push");
    let (secret, public) = signing_key(&dir.join("keys"));
    let (t1, t2) = (dir.join("t1.pol"), dir.join("t2.pol"));
    init_policy("tether", 1, &t1);
    init_policy("tether", 2, &t2);
    let signed = |file: &Path, role, counter, name: &str| {
        let f = dir.join(name);
        std::fs::write(
            &f,
            sign(&std::fs::read(file).unwrap(), role, counter, &secret).unwrap(),
        )
        .unwrap();
        f
    };
    let start = signed(&t1, Role::Tether, 5, "start.pol");
    let good = signed(&t2, Role::Tether, 6, "good.pol");
    // Signed for the satellite slot: the controller's trust check refuses it for its role.
    let wrong_role = signed(&t2, Role::Satellite, 7, "wrong-role.pol");
    let corrupt = dir.join("corrupt.pol");
    let mut b = std::fs::read(&good).unwrap();
    b[12345] ^= 0x80;
    std::fs::write(&corrupt, b).unwrap();
    // Both hosts fly the same scenario: the controller trusts the key, the tether level only.
    let scen = dir.join("across-trusted.toml");
    std::fs::write(
        &scen,
        format!(
            "{}\n[policies]\ntrust = \"{}\"\nsatellite = \"none\"\n",
            std::fs::read_to_string(scenario("across")).unwrap(),
            public.display()
        ),
    )
    .unwrap();
    let scen = scen.to_str().unwrap();
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let start_s = start.display().to_string();
    let swap = |t: f64, f: &Path| format!("{t}:{}", f.display());
    let plant = plant_side(
        &h,
        &ep,
        &out,
        &[
            "--scenario",
            scen,
            // Long enough (a few seconds of wall time) for the push below to land mid-run.
            "--duration",
            "60",
            "--tether-policy",
            &start_s,
            "--swap",
            &swap(4.0, &corrupt),
            "--swap",
            &swap(8.0, &wrong_role),
            "--swap",
            &swap(14.0, &good),
        ],
    );
    let ctrl = controller_side(
        &h,
        &ep,
        &ctrl_out,
        &["--scenario", scen, "--tether-policy", &start_s],
    );
    // `controller push-policy` on the plant's host, while the run flies: the controller's
    // reason comes back to it across the link.
    wait_for_commands(&out, 100);
    let prefix = std::fs::read_to_string(out.join("prefix")).unwrap();
    let mut push = h.on(true, &bin_dir().join("controller"));
    push.args(["push-policy", "--prefix", prefix.trim()])
        .arg(&wrong_role);
    let o = output_within(push, WATCHDOG, "controller push-policy");
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{said}");
    assert!(said.contains("signed for the satellite slot"), "{said}");
    let summary = finish(plant, ctrl, &out, &ctrl_out);

    let swaps = summary["policy_swaps"].as_array().unwrap();
    let outcomes: Vec<&str> = swaps
        .iter()
        .map(|s| s["outcome"].as_str().unwrap())
        .collect();
    assert_eq!(outcomes, ["rejected", "rejected", "accepted"], "{swaps:#?}");
    let reason = |i: usize| swaps[i]["reason"].as_str().unwrap();
    assert!(
        reason(0).starts_with("policy rejected: CRC-32 mismatch"),
        "{swaps:#?}"
    );
    assert!(
        reason(1).contains("signed for the satellite slot"),
        "{swaps:#?}"
    );
    assert_eq!(swaps[2]["file"], good.display().to_string(), "{swaps:#?}");
    // The start policy flew every step until the accepted one, from its acknowledged step on.
    assert_eq!(summary["missed_commands"], 0, "{summary:#}");
    let col = policy_column(&out.join("trace.csv"));
    assert_eq!(col.len(), 6001);
    let changes: Vec<u64> = col
        .windows(2)
        .filter(|w| w[0].1 != w[1].1)
        .map(|w| w[1].0)
        .collect();
    assert_eq!(
        changes,
        [swaps[2]["at_step"].as_u64().unwrap()],
        "{swaps:#?}"
    );
    // The controller's own record on its host: the tagged line of the policy it started with,
    // then all four swaps, the command line's among them.
    let record = std::fs::read_to_string(ctrl_out.join("policy-swaps.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = record
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines[0]["started"], "tether", "{record}");
    let codes: Vec<String> = lines[1..]
        .iter()
        .map(|l| l["signature"].to_string())
        .collect();
    assert_eq!(codes.len(), 4, "{record}");
    assert_eq!(
        codes.iter().filter(|c| *c == "\"wrong-role\"").count(),
        2,
        "{record}"
    );
    let link = &summary["link"];
    assert_eq!(link["policy_pushes"], 4, "{link:#}");
    assert_eq!(link["policy_push_failures"], 0, "{link:#}");
}

/// The 100 s deployment (`scenarios/deployment.toml`, the default of `sil run` and
/// `plant-sim simulate`) in lockstep across the two namespaces, beside a local lockstep
/// `sil run` of the same scenario in the same test: both traces equal `simulate`'s byte for
/// byte, and the wall times are printed with their ratio. Slow (two 100 s runs in lockstep,
/// plus simulate), so not in CI:
/// `TTFS_REQUIRE_NETNS=1 cargo test --release -p ttfs-tests --test across_hosts -- --ignored --nocapture`
#[test]
#[ignore = "two 100 s lockstep runs; run by hand for its figure in docs/measurements.md"]
fn the_100_s_deployment_in_lockstep_across_two_hosts_equals_simulate_beside_a_local_run() {
    let Some(h) = Hosts::make("d100") else {
        return;
    };
    let dir = tmp("across-100");
    let scen = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/deployment.toml");
    let scen = scen.to_str().unwrap();
    let sim = simulate(Path::new(scen), &dir.join("sim"));
    // The local run first, then the one across the hosts, one after the other on this machine.
    let local = dir.join("local");
    let mut run = sil();
    run.args([
        "run",
        "--mode",
        "lockstep",
        "--quiet",
        "--scenario",
        scen,
        "--out",
    ])
    .arg(&local);
    let o = output_within(run, WATCHDOG, "sil run (local)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let local_summary = json(&local.join("summary.json"));
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let plant = plant_side(&h, &ep, &out, &["--scenario", scen]);
    let ctrl = controller_side(&h, &ep, &ctrl_out, &["--scenario", scen]);
    let summary = finish(plant, ctrl, &out, &ctrl_out);
    for (what, o) in [("local", &local), ("across hosts", &out)] {
        let t = std::fs::read(o.join("trace.csv")).unwrap();
        assert!(t == sim, "the {what} trace differs from simulate's");
    }
    assert_eq!(summary["steps"], 10001, "{summary:#}");
    assert_eq!(summary["link"]["messages_lost"], 0, "{summary:#}");
    let loop_s = |s: &serde_json::Value| s["plant_loop_wall_s"].as_f64().unwrap();
    let (a, l) = (loop_s(&summary), loop_s(&local_summary));
    eprintln!(
        "100 s deployment, lockstep: across two namespaces plant loop {a:.2} s (sil run wall \
         {:.2} s), local {l:.2} s (wall {:.2} s): {:.2}x; both traces byte-identical to \
         simulate's; link round trip p50 {} us, p99 {} us; load average {}",
        summary["wall_s"].as_f64().unwrap(),
        local_summary["wall_s"].as_f64().unwrap(),
        a / l,
        summary["link"]["round_trip_us"]["p50"],
        summary["link"]["round_trip_us"]["p99"],
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
}

/// The realtime figure of docs/measurements.md ("Across hosts"): 60 s at 100 Hz across the
/// two namespaces beside a local realtime `sil run` of the same scenario, one after the other;
/// prints the missed commands and the round-trip percentiles of both. Slow (two 60 s runs), so not in CI:
/// `TTFS_REQUIRE_NETNS=1 cargo test --release -p ttfs-tests --test across_hosts -- --ignored --nocapture`
#[test]
#[ignore = "two 60 s realtime runs; run by hand for its figure in docs/measurements.md"]
fn a_60_s_realtime_run_across_two_hosts_beside_a_local_one() {
    let Some(h) = Hosts::make("rt60") else {
        return;
    };
    let dir = tmp("across-rt60");
    let local = dir.join("local");
    let mut run = sil();
    run.args([
        "run",
        "--mode",
        "realtime",
        "--duration",
        "60",
        "--quiet",
        "--out",
    ])
    .arg(&local);
    let o = output_within(run, WATCHDOG, "sil run (local)");
    let local_summary = json(&local.join("summary.json"));
    assert!(
        o.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = endpoint("tcp");
    let plant = plant_side(&h, &ep, &out, &["--mode", "realtime", "--duration", "60"]);
    let ctrl = controller_side(&h, &ep, &ctrl_out, &[]);
    let summary = finish(plant, ctrl, &out, &ctrl_out);
    assert_eq!(summary["steps"], 6001, "{summary:#}");
    let local_timing = json(&local.join("timing.json"));
    eprintln!(
        "realtime 60 s: across two namespaces {} of 6001 commands missed, passed {}, link round \
         trip p50 {} us p99 {} us, plant round trip p50 {} us p99 {} us; local {} missed, \
         passed {}, round trip p50 {} us p99 {} us; load average {}",
        summary["missed_commands"],
        summary["passed"],
        summary["link"]["round_trip_us"]["p50"],
        summary["link"]["round_trip_us"]["p99"],
        summary["link"]["plant_round_trip_us"]["p50"],
        summary["link"]["plant_round_trip_us"]["p99"],
        local_summary["missed_commands"],
        local_summary["passed"],
        local_timing["round_trip_us"]["p50"],
        local_timing["round_trip_us"]["p99"],
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
}
