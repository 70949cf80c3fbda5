//! The firmware under QEMU flies 2 s of the default deployment with the shipped policies,
//! in-process against the plant (`plant_sim::plant::simulation::Simulation` <-> QEMU), and agrees with the same
//! run on the host's control core, within the f32 rounding of the target's laws (PD alone
//! too: docs/model.md, "Precision on the target").
//!
//! Skipped, with one line naming what is missing and how to install it, only when
//! `qemu-system-arm` or the firmware's target is not installed (`cargo xtask test` lists the
//! skip at its end; `TTFS_REQUIRE_ALL=1`, as `.ci/run` sets, makes it a failure).
use std::path::{Path, PathBuf};

use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, Reference};
use msgs::frame::Request;
use msgs::{Command, State};
use pil::figures::{period_share_percent, Percentiles};
use pil::{Target, TargetConfig};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::trace::Row;
use plant_sim::plant::simulation::Simulation;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The columns compared: the 18 state values, 9 command values, position and length errors.
const COLUMNS: usize = 18 + 9 + 2;

fn column_name(i: usize) -> String {
    const Y: [&str; 18] = [
        "x1", "y1", "x2", "y2", "x3", "y3", "vx1", "vy1", "vx2", "vy2", "vx3", "vy3", "l12", "l23",
        "l13", "l12dot", "l23dot", "l13dot",
    ];
    const C: [&str; 9] = [
        "nu1", "nu2", "nu3", "ux1", "uy1", "ux2", "uy2", "ux3", "uy3",
    ];
    match i {
        0..18 => Y[i].into(),
        18..27 => C[i - 18].into(),
        27 => "pos_err".into(),
        _ => "len_err".into(),
    }
}

/// One run's rows: every compared column per step.
fn row(s: &Scenario, sim: &Simulation, state: &State, command: &Command) -> [f64; COLUMNS] {
    let reference = Reference::at(state.t, &s.reference_params());
    let r = Row {
        state,
        tensions: &sim.tensions(),
        command,
        reference: &reference,
        measured: state,
        estimate: None,
    };
    let mut v = [0.0; COLUMNS];
    v[..18].copy_from_slice(&state.y);
    v[18..21].copy_from_slice(&command.nu);
    v[21..27].copy_from_slice(&command.u);
    v[27] = r.position_error();
    v[28] = state
        .tether_lengths()
        .iter()
        .fold(0.0f64, |m, l| m.max((l - reference.l).abs()));
    v
}

/// The default deployment, its first 2 s.
fn scenario() -> Scenario {
    let text = std::fs::read_to_string(repo("scenarios/deployment.toml")).unwrap();
    let text = text
        .replace("duration = 100.0", "duration = 2.0")
        .replace("settle_time = 10.0", "settle_time = 1.0");
    assert!(text.contains("duration = 2.0") && text.contains("settle_time = 1.0"));
    Scenario::from_toml_str(&text, "deployment.toml, first 2 s").unwrap()
}

fn fly_host(with_policies: bool) -> Vec<[f64; COLUMNS]> {
    let s = scenario();
    let c = Controller::new(s.controller_config());
    fly_host_core(&s, c, with_policies).rows
}

/// Flies `s` on the host core `c`, with the shipped policies or PD only.
fn fly_host_core(s: &Scenario, mut c: Controller, with_policies: bool) -> Flown {
    if with_policies {
        let mut t = TetherMlp::boxed();
        t.load_bytes(&std::fs::read(repo("policies/tether.policy")).unwrap())
            .unwrap();
        let mut sat = SatelliteMlp::boxed();
        sat.load_bytes(&std::fs::read(repo("policies/satellite.policy")).unwrap())
            .unwrap();
        c.activate(AnyPolicy::Tether(t));
        c.activate(AnyPolicy::Satellite(sat));
    }
    let mut sim = s.simulation();
    let mut out = Flown {
        rows: Vec::new(),
        instructions: Vec::new(),
        flags: Vec::new(),
    };
    loop {
        let state = sim.state();
        let mut command = Command::ZERO;
        c.step(&state, &mut command).unwrap();
        out.rows.push(row(s, &sim, &state, &command));
        out.flags.push(command.flags);
        if sim.is_done() {
            return out;
        }
        // The plant applies it through its actuators: the limits, the fault, the valves.
        sim.actuate(&mut command);
        sim.advance(&command);
    }
}

struct Flown {
    rows: Vec<[f64; COLUMNS]>,
    instructions: Vec<u32>,
    flags: Vec<u32>,
}

fn fly_target(target: &mut Target) -> Flown {
    fly_target_on(target, &scenario())
}

fn fly_target_on(target: &mut Target, s: &Scenario) -> Flown {
    let mut sim = s.simulation();
    let mut out = Flown {
        rows: Vec::new(),
        instructions: Vec::new(),
        flags: Vec::new(),
    };
    loop {
        let state = sim.state();
        let answer = target
            .step(&state)
            .unwrap_or_else(|e| panic!("step {}: {e}", state.step));
        let mut command = Command::ZERO;
        answer.write_into(&mut command);
        out.rows.push(row(s, &sim, &state, &command));
        out.instructions.push(answer.instructions);
        out.flags.push(answer.flags);
        if sim.is_done() {
            return out;
        }
        sim.actuate(&mut command);
        sim.advance(&command);
    }
}

/// (largest |difference| of any column, its column, its step).
fn largest_difference(a: &[[f64; COLUMNS]], b: &[[f64; COLUMNS]]) -> (f64, usize, usize) {
    assert_eq!(a.len(), b.len());
    let mut worst = (0.0, 0, 0);
    for (k, (ra, rb)) in a.iter().zip(b).enumerate() {
        for i in 0..COLUMNS {
            let d = (ra[i] - rb[i]).abs();
            if d > worst.0 {
                worst = (d, i, k);
            }
        }
    }
    worst
}

fn column_difference(a: &[[f64; COLUMNS]], b: &[[f64; COLUMNS]], i: usize) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0, |m: f64, (ra, rb)| m.max((ra[i] - rb[i]).abs()))
}

/// The firmware under QEMU, or None where this machine lacks QEMU or the firmware's target
/// (a skip, named in one line: [`xtask::skip`]).
fn target() -> Option<Target> {
    let qemu = PathBuf::from(pil::target::QEMU);
    if let Some(why) = pil::firmware::missing_prerequisite(&qemu) {
        xtask::skip(file!(), &why, &[]);
        return None;
    }
    let config = TargetConfig::new(pil::firmware::elf().unwrap_or_else(|e| panic!("{e}")));
    Some(Target::start(&config).unwrap_or_else(|e| {
        panic!(
            "the firmware {} did not boot with the shipped policies: {e}",
            config.elf.display()
        )
    }))
}

#[test]
fn the_firmware_flies_the_shipped_policies_and_pd_like_the_host_core() {
    let Some(mut target) = target() else {
        return;
    };
    let boot = target.boot_report().clone();
    let file_hash = |p: &str| {
        let b = std::fs::read(repo(p)).unwrap();
        msgs::policy::decode(&b).unwrap().hash()
    };
    assert_eq!(boot.tether_hash, file_hash("policies/tether.policy"));
    assert_eq!(boot.satellite_hash, file_hash("policies/satellite.policy"));

    // With both shipped policies.
    let host = fly_host(true);
    let pil = fly_target(&mut target);
    assert_eq!(pil.rows.len(), 201);
    assert!(
        pil.flags
            .iter()
            .all(|f| f & msgs::command_flags::POLICY_ACTIVE != 0),
        "the policies flew every step"
    );
    let (worst, col, step) = largest_difference(&host, &pil.rows);
    let pos = column_difference(&host, &pil.rows, 27);
    let len = column_difference(&host, &pil.rows, 28);
    let ins = Percentiles::of(&pil.instructions);
    let report = target.request(Request::Report).unwrap();
    eprintln!(
        "PIL vs host core, 2 s of the deployment with both shipped policies: position error \
         differs by at most {pos:.3e} m, tether length error by {len:.3e} m; largest difference \
         of any column {worst:.3e} ({} at step {step})",
        column_name(col)
    );
    eprintln!(
        "instructions per step p50 {} p99 {} max {} (resolution {}; {:.2} % of 10 ms at 168 MHz \
         for the max); stack high-water {} of {} bytes; bad frames target {:?} host {:?}",
        ins.p50,
        ins.p99,
        ins.max,
        report.instructions_per_tick,
        period_share_percent(ins.max),
        report.stack_used,
        report.stack_size,
        report.bad_frames,
        target.bad_frames()
    );
    assert!(pos <= 1e-4, "position error differs by {pos} m");
    assert!(len <= 1e-4, "tether length error differs by {len} m");
    assert_eq!(report.steps, 201);
    assert_eq!(report.bad_frames.total(), 0);
    assert_eq!(target.bad_frames().total(), 0);
    assert!(ins.max > 0 && report.stack_used > 0);
    assert!(
        report.stack_used < report.stack_size,
        "the stack stayed within its region"
    );

    // PD only: the target forms the deviation from the reference in f64 like the host and
    // flies the PD laws on it in f32 (docs/model.md, "Precision on the target"), so each
    // command differs by f32 rounding of itself: at most a few 1e-7 V of the ~5.5 V reel
    // command. A deviation taken in f32 (positions of ~58 m, f32 step 4e-6 m) would move the
    // commands by ~1e-5.
    let r = target
        .request(Request::Policies {
            tether: false,
            satellite: false,
        })
        .unwrap();
    assert_eq!(r.policy_hash, 0);
    let host = fly_host(false);
    let pd = fly_target(&mut target);
    let (worst, col, step) = largest_difference(&host, &pd.rows);
    let commands = (18..27)
        .map(|c| column_difference(&host, &pd.rows, c))
        .fold(0.0, f64::max);
    let (pos, len) = (
        column_difference(&host, &pd.rows, 27),
        column_difference(&host, &pd.rows, 28),
    );
    let pd_ins = Percentiles::of(&pd.instructions);
    eprintln!(
        "PD only: largest difference of any column {worst:e} ({} at step {step}), of a \
         command {commands:e}, of the position error {pos:e} m, of the length error {len:e} \
         m; instructions per step p50 {} p99 {} max {}",
        column_name(col),
        pd_ins.p50,
        pd_ins.p99,
        pd_ins.max
    );
    assert!(commands <= 2e-6, "a PD command differs by {commands}");
    assert!(
        pos <= 1e-8 && len <= 1e-8,
        "PD only: errors differ by {pos} m, {len} m"
    );
}

#[test]
fn killing_qemu_ends_the_link_with_an_error_not_a_command() {
    let Some(mut target) = target() else {
        return;
    };
    let s = scenario();
    let sim = s.simulation();
    target.step(&sim.state()).unwrap();
    let pid = target.pid();
    std::process::Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap();
    let e = target.step(&sim.state()).unwrap_err();
    assert!(
        matches!(e, pil::LinkError::Closed | pil::LinkError::Timeout { .. }),
        "{e}"
    );
    // The socket closes as QEMU exits, a moment before the process is reaped.
    let t0 = std::time::Instant::now();
    while target.is_running() && t0.elapsed() < std::time::Duration::from_secs(5) {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(!target.is_running());
}

/// The fault detector on the board: `tests/scenarios/pil-stuck.toml` (uy2 stuck at 0.5 m/s^2
/// from 4 s, latch valves, the ride, the navigation filter), its first 6 s on the true state,
/// with the run's whole controller configuration sent over the link as `sil run` sends it,
/// against the host core configured from the same message: the detection, the valve and the
/// ride come at the same step with the same flags, and the trajectories agree within the f32
/// rounding of the target's laws. Prints the instructions per step, the detector's cost on the
/// board (docs/pil.md).
#[test]
fn the_firmware_s_fault_detector_finds_a_stuck_thruster_at_the_host_core_s_step() {
    let Some(mut target) = target() else {
        return;
    };
    let text = std::fs::read_to_string(repo("tests/scenarios/pil-stuck.toml")).unwrap();
    let text = text.replace("duration = 10.0", "duration = 6.0");
    assert!(text.contains("duration = 6.0"));
    let s = Scenario::from_toml_str(&text, "pil-stuck.toml, first 6 s").unwrap();
    let message = s.controller_setup().message();
    let host_core = controller::configure::configure(&message)
        .unwrap()
        .controller();
    let host = fly_host_core(&s, host_core, true);
    pil::bridge::configure(&mut target, &message, std::time::Duration::from_secs(60)).unwrap();
    let pil = fly_target_on(&mut target, &s);
    assert_eq!(pil.rows.len(), 601);
    let detected = |f: &Flown| {
        f.flags
            .iter()
            .position(|f| f & msgs::command_flags::SATELLITE_FAULT_DETECTED != 0)
    };
    let at = detected(&host).expect("the host core finds the stuck thruster");
    assert!((400..500).contains(&at), "detected at step {at}");
    assert_eq!(
        detected(&pil),
        Some(at),
        "the board finds it at the host's step"
    );
    assert_eq!(pil.flags, host.flags, "the same flags every step");
    let (worst, col, step) = largest_difference(&host.rows, &pil.rows);
    let pos = column_difference(&host.rows, &pil.rows, 27);
    let len = column_difference(&host.rows, &pil.rows, 28);
    let before = Percentiles::of(&pil.instructions[..at]);
    let after = Percentiles::of(&pil.instructions[at..]);
    eprintln!(
        "PIL vs host core, pil-stuck.toml's first 6 s with the detector: detected at step {at} \
         on both; position error differs by at most {pos:.3e} m, tether length error by \
         {len:.3e} m; largest difference of any column {worst:.3e} ({} at step {step})",
        column_name(col)
    );
    eprintln!(
        "instructions per step before the detection p50 {} p99 {} max {} ({:.2} / {:.2} % of \
         10 ms at 168 MHz); after it p50 {} max {}",
        before.p50,
        before.p99,
        before.max,
        period_share_percent(before.p50),
        period_share_percent(before.max),
        after.p50,
        after.max
    );
    assert!(pos <= 1e-4, "position error differs by {pos} m");
    assert!(len <= 1e-4, "tether length error differs by {len} m");

    // The default deployment's setup (the detector on, no filter), its first 6 s (the
    // detector judges from 2 s on): the step docs/pil.md quotes against the period.
    let text = std::fs::read_to_string(repo("scenarios/deployment.toml")).unwrap();
    let text = text
        .replace("duration = 100.0", "duration = 6.0")
        .replace("settle_time = 10.0", "settle_time = 1.0");
    assert!(text.contains("duration = 6.0") && text.contains("settle_time = 1.0"));
    let s = Scenario::from_toml_str(&text, "deployment.toml, first 6 s").unwrap();
    let message = s.controller_setup().message();
    assert!(message.fault_detection.is_some() && message.estimator.is_none());
    let host_core = controller::configure::configure(&message)
        .unwrap()
        .controller();
    let host = fly_host_core(&s, host_core, true);
    pil::bridge::configure(&mut target, &message, std::time::Duration::from_secs(60)).unwrap();
    let pil = fly_target_on(&mut target, &s);
    assert_eq!(pil.flags, host.flags, "the same flags every step");
    let len = column_difference(&host.rows, &pil.rows, 28);
    let ins = Percentiles::of(&pil.instructions);
    eprintln!(
        "the default deployment's setup, 6 s: instructions per step p50 {} p99 {} max {} \
         ({:.2} / {:.2} % of 10 ms at 168 MHz); tether length error differs by {len:.3e} m",
        ins.p50,
        ins.p99,
        ins.max,
        period_share_percent(ins.p50),
        period_share_percent(ins.max)
    );
    assert!(len <= 1e-4, "tether length error differs by {len} m");
}

/// The firmware configures its core from the run's controller configuration over the link, as
/// `controller::configure` reads it on the host: a value it refuses is answered with its key and
/// the value (which `pil-bridge run` reports, failing the run), and the core keeps what it had.
#[test]
fn the_firmware_takes_the_runs_configuration_and_refuses_a_bad_value_naming_its_key() {
    let Some(mut target) = target() else {
        return;
    };
    let boot_hash = target.boot_report().policy_hash;
    let setup = scenario().controller_setup();
    let model = setup
        .fault_detection
        .expect("the detector is on by default")
        .model;
    let timeout = std::time::Duration::from_secs(60);
    let refused = |target: &mut Target, m: msgs::config::ControllerConfig| {
        pil::bridge::configure(target, &m, timeout)
            .unwrap_err()
            .to_string()
    };
    let mut bad = setup.message();
    bad.gains.kd2 = f64::NAN;
    assert_eq!(
        refused(&mut target, bad),
        "the firmware refused the controller configuration: gains.kd2 = NaN is not allowed: it \
         must be finite"
    );
    let mut bad = setup.message();
    if let Some(d) = bad.fault_detection.as_mut() {
        d.reallocation.max_shift = 2.5;
    }
    assert_eq!(
        refused(&mut target, bad),
        "the firmware refused the controller configuration: \
         fault_detection.reallocation.max_shift = 2.5 is not allowed: it must be a length within \
         [0, 2] m"
    );
    let mut bad = setup.message();
    bad.estimator = Some(msgs::estimator::EstimatorSettings { dt: -0.01, ..model });
    let e = refused(&mut target, bad);
    assert!(
        e.starts_with(
            "the firmware refused the controller configuration: estimator: estimator setting \
             `dt` = -0.01 is not allowed"
        ),
        "{e}"
    );
    // Another version is refused by the firmware itself, saying what to do.
    let mut other = setup.message();
    other.version += 1;
    let r = target.request(Request::Configure(other)).unwrap();
    assert!(
        r.config_error.starts_with(&format!(
            "configuration version {} is not version {}",
            other.version,
            msgs::config::VERSION
        )),
        "{}",
        r.config_error
    );
    // The refusals left the boot's configuration: no filter, no detector.
    assert!(!r.estimator_on && !r.fault_detector_on, "{r:?}");

    // The run's configuration is taken: the detector on, the policies still flying.
    pil::bridge::configure(&mut target, &setup.message(), timeout).unwrap();
    let r = target.request(Request::Report).unwrap();
    assert!(
        r.config_error.is_empty() && r.fault_detector_on && !r.estimator_on,
        "{r:?}"
    );
    assert_eq!(r.policy_hash, boot_hash, "the policies still fly");
    assert_ne!(boot_hash, 0);
}
