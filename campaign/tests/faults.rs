//! Actuator and sensor faults (`[faults]`) and the control core's fault detector, as
//! `plant-sim simulate` and campaigns fly them: each kind changes what the plant applies or
//! measures from its time on; the detector trips on each kind in a short run, on the level
//! the fault strikes, and not on a fault-free run; after a detection the learned term of that
//! level is off (the trace's flags, and the command equals PD there).
use controller::{Gains, Reference};
use msgs::{command_flags, Command, State};
use plant_sim::closed_loop::policies::{plan_policies_in_process, PolicyArgs};
use plant_sim::closed_loop::report::Report;
use plant_sim::closed_loop::runner::{run_in_process_observed, Recorder};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::plant::faults::FaultKind;

/// The shipped deployment cut to 30 s, with the sensors and the thrust limit of the dispersed
/// campaign, the navigation filter on, and `faults`.
fn scenario(faults: &str) -> Scenario {
    let text = format!(
        "duration = 30.0\n[sensors]\nposition_noise = 0.005\nvelocity_noise = 0.0005\nseed = 5\n\
         [actuators]\nmax_thrust = 1.0\n[estimator]\nenabled = true\n{faults}"
    );
    Scenario::from_toml_str(&text, "faults-test").unwrap()
}

struct Run {
    report: Report,
    steps: Vec<(State, State, Command)>,
}

/// Flies `s` with the shipped policies (PD + SAC), keeping every step's truth, what the
/// controller saw and the applied command.
fn fly(s: &Scenario) -> Run {
    let plan = plan_policies_in_process(&PolicyArgs::default(), s).unwrap();
    assert!(
        plan.tether.is_some() && plan.satellite.is_some(),
        "the shipped policies fly"
    );
    fly_plan(s, plan)
}

/// Flies `s` with PD alone.
fn fly_pd(s: &Scenario) -> Run {
    let args = PolicyArgs {
        pd_only: true,
        ..PolicyArgs::default()
    };
    let plan = plan_policies_in_process(&args, s).unwrap();
    assert!(plan.tether.is_none() && plan.satellite.is_none());
    fly_plan(s, plan)
}

fn fly_plan(s: &Scenario, plan: plant_sim::closed_loop::policies::PolicyPlan) -> Run {
    let mut c = plan.in_process_controller(s).unwrap();
    let mut rec = Recorder::<std::io::Sink>::new(s, None, 1).unwrap();
    let mut steps = Vec::new();
    run_in_process_observed(s, &mut c, &mut rec, |v| {
        steps.push((*v.truth, *v.seen, *v.applied))
    })
    .unwrap();
    let peaks = c.fault_detector().unwrap().peak_residuals();
    eprintln!("{}: peak residuals {peaks:?}", s.name);
    Run {
        report: rec.finish().unwrap().0,
        steps,
    }
}

const STUCK: &str = "[faults]\nkind = \"thruster_stuck\"\naxis = 3\ntime = 12.0\nvalue = 0.4\n";
const LOST: &str = "[faults]\nkind = \"thruster_lost\"\naxis = 0\ntime = 12.0\n";
const REEL: &str = "[faults]\nkind = \"reel_torque\"\naxis = 1\ntime = 12.0\nfraction = 0.6\n";
const FREEZE: &str = "[faults]\nkind = \"length_sensor_freeze\"\naxis = 2\ntime = 12.0\n";

#[test]
fn each_fault_kind_changes_what_the_plant_applies_or_measures_from_its_time_on() {
    let healthy = fly(&scenario(""));
    let k0 = 1200; // t = 12 s
                   // Thrust axis 3 is 0.4 m/s^2 from its time on, and what it was commanded before.
    let stuck = fly(&scenario(STUCK));
    assert!(stuck.steps[..k0].iter().all(|(_, _, c)| c.u[3] != 0.4));
    assert!(stuck.steps[k0..].iter().all(|(_, _, c)| c.u[3] == 0.4));
    assert_eq!(
        stuck.steps[..k0],
        healthy.steps[..k0],
        "nothing changes before"
    );
    let lost = fly(&scenario(LOST));
    assert!(lost.steps[k0..].iter().all(|(_, _, c)| c.u[0] == 0.0));
    assert!(lost.steps[..k0].iter().all(|(_, _, c)| c.u[0] != 0.0));
    // The frozen sensor reads what it read at the fault's step; the truth moves on.
    let frozen = fly(&scenario(FREEZE));
    let held = frozen.steps[k0].1.y[14];
    assert!(frozen.steps[k0..]
        .iter()
        .all(|(_, seen, _)| seen.y[14] == held));
    let (truth_end, _, _) = frozen.steps.last().unwrap();
    assert!(truth_end.y[14] > held + 10.0, "the tether deploys on");
    // The weaker reel answers a voltage step at 0.4 of the healthy rate (Eq. 6 scaled).
    let s = scenario(REEL);
    let mut sim = s.simulation();
    let f = *sim.fault().unwrap();
    assert_eq!(
        f.kind,
        FaultKind::ReelTorque {
            reel: 1,
            fraction: 0.6
        }
    );
    let mut c = Command::ZERO;
    c.nu = [8.0; 3];
    sim.restart_at(k0 as u64 - 1, s.initial);
    sim.actuate(&mut c);
    assert_eq!(
        sim.plant().torque_scale,
        [1.0; 3],
        "healthy before its time"
    );
    sim.restart_at(k0 as u64, s.initial);
    sim.actuate(&mut c);
    assert_eq!(sim.plant().torque_scale, [1.0, 0.4, 1.0]);
    let input = plant_sim::plant::dynamics::Input { nu: c.nu, u: c.u };
    let dy = sim.plant().derivative(12.0, &s.initial, &input);
    assert!((dy[16] / dy[15] - 0.4).abs() < 1e-12, "{}", dy[16] / dy[15]);
    sim.advance(&c);
    let rate = |j: usize| sim.y()[15 + j] - s.initial[15 + j];
    assert!(
        ((rate(1) / rate(0)) - 0.4).abs() < 0.03,
        "{}",
        rate(1) / rate(0)
    );
    assert_eq!(rate(0), rate(2));
    assert_eq!(c.nu, [8.0; 3], "the command is not touched");
}

/// The step of the first command with `bit`, if any.
fn first_flag(run: &Run, bit: u32) -> Option<usize> {
    run.steps.iter().position(|(_, _, c)| c.flags & bit != 0)
}

#[test]
fn the_detector_trips_on_each_kind_on_its_level_and_not_on_a_fault_free_run() {
    let healthy = fly(&scenario(""));
    assert_eq!(healthy.report.fault_detection, None, "no false alarm");
    assert!(!healthy.report.false_alarm());
    for (faults, level_bit, other_bit, within) in [
        (
            STUCK,
            command_flags::SATELLITE_FAULT_DETECTED,
            command_flags::TETHER_FAULT_DETECTED,
            1.0,
        ),
        (
            LOST,
            command_flags::SATELLITE_FAULT_DETECTED,
            command_flags::TETHER_FAULT_DETECTED,
            5.0,
        ),
        (
            REEL,
            command_flags::TETHER_FAULT_DETECTED,
            command_flags::SATELLITE_FAULT_DETECTED,
            10.0,
        ),
        (
            FREEZE,
            command_flags::TETHER_FAULT_DETECTED,
            command_flags::SATELLITE_FAULT_DETECTED,
            1.0,
        ),
    ] {
        let s = scenario(faults);
        let run = fly(&s);
        let kind = s.faults.unwrap().kind.name();
        let at = first_flag(&run, level_bit)
            .unwrap_or_else(|| panic!("{kind}: not detected ({:?})", run.report.fault_detection));
        let t = at as f64 * 0.01;
        eprintln!("{kind}: detected at {t} s");
        assert!(
            (12.0..12.0 + within).contains(&t),
            "{kind}: detected at {t} s"
        );
        // Latched: every later command carries the flag.
        assert!(run.steps[at..]
            .iter()
            .all(|(_, _, c)| c.flags & level_bit != 0));
        assert_eq!(
            first_flag(&run, other_bit),
            None,
            "{kind}: the other level is healthy"
        );
        assert_eq!(run.report.fault_detected_at(), Some(t));
        assert!(!run.report.false_alarm());
    }
}

/// After a thruster detection PD alone flies the satellite level; after a reel detection PD
/// and the ramp's steady voltage fly the tether level; after a frozen length sensor is
/// isolated the tether policy flies on, on the length carried on the reel speeds (the reel
/// residual, on the filter's estimate, may trip first: the freeze pulls the estimated reel
/// speed). The other level's policy flies on throughout.
#[test]
fn after_a_detection_the_faulty_level_flies_what_its_fault_leaves() {
    let gains = Gains::default();
    let rp = controller::ReferenceParams::default();
    for (faults, tether) in [(LOST, false), (REEL, true), (FREEZE, true)] {
        let s = scenario(faults);
        let detector = s.fault_detection.expect("on by default");
        let run = fly(&s);
        let bit = if tether {
            command_flags::TETHER_FAULT_DETECTED
        } else {
            command_flags::SATELLITE_FAULT_DETECTED
        };
        let at = first_flag(&run, bit).unwrap();
        let freeze = faults == FREEZE;
        let mut learned_before = false;
        for (k, (truth, _, c)) in run.steps.iter().enumerate() {
            // The law flies the filter's estimate, which the command carries.
            let flown = State::new(truth.step, truth.t, *c.estimated().unwrap());
            let r = Reference::at(truth.t, &rp);
            let (pd, got): (Vec<f64>, Vec<f64>) = if tether {
                let ramp = controller::core::ride::ramp_voltage(r.ldot, &detector);
                let pd = controller::core::pd::reel_voltage(&gains, &flown, &r);
                let pd = if k >= at { pd.map(|v| v + ramp) } else { pd };
                (pd.to_vec(), c.nu.to_vec())
            } else {
                // Axis 0 is the lost one; the others are as commanded (within the limit).
                let pd = controller::core::pd::thrust(&gains, &flown, &r);
                (pd[1..].to_vec(), c.u[1..].to_vec())
            };
            // The plant clips the thrust at the 1 m/s^2 limit.
            let limit = if tether { f64::INFINITY } else { 1.0 };
            let same = pd
                .iter()
                .zip(&got)
                .all(|(a, b)| (a.clamp(-limit, limit) - b).abs() < 1e-12);
            if freeze && k >= at + 100 {
                // Isolated (0.06 s after the freeze on the 1 m/s ramp, whichever residual
                // tripped first): the tether policy's term flies again on top of PD.
                let pd = controller::core::pd::reel_voltage(&gains, &flown, &r);
                assert!(
                    !same && pd.iter().zip(&got).all(|(a, b)| (a - b).abs() > 0.1),
                    "step {k}: the tether policy flies after the isolation: PD {pd:?} vs {got:?}"
                );
            } else if k >= at && !freeze {
                assert!(same, "step {k}: after the detection: {pd:?} vs {got:?}");
            } else if k < at && !same {
                learned_before = true;
            }
            if k >= at {
                // The other level's policy still flies.
                assert!(
                    c.flags & command_flags::POLICY_ACTIVE != 0,
                    "step {k}: flags {:#b}",
                    c.flags
                );
            }
        }
        assert!(learned_before, "the learned term flew before the detection");
    }
}

/// A frozen length sensor (l23 at 40 s) on the default deployment with the navigation filter
/// and the shipped policies: the length-rate residual isolates the sensor within a tenth of a
/// second, and the tether policy flies on on the length carried on the reel speeds. The
/// largest tether length error after the fault stays under 0.02 m (0.006 m: what the policy
/// did on the frozen reading for the 0.06 s before the detection); with the detection at
/// 0.25-0.38 s it was 0.080 m, and when the tether level flew PD alone from the detection on,
/// PD's ramp lag came back (0.8 m).
#[test]
fn after_a_length_freeze_the_tether_length_error_stays_under_two_centimetres() {
    let text = "[estimator]\nenabled = true\n\
                [faults]\nkind = \"length_sensor_freeze\"\naxis = 1\ntime = 40.0\n";
    let s = Scenario::from_toml_str(text, "frozen").unwrap();
    let run = fly(&s);
    let rp = controller::ReferenceParams::default();
    let at = first_flag(&run, command_flags::TETHER_FAULT_DETECTED).expect("detected");
    assert!((4000..4010).contains(&at), "detected at step {at}");
    let worst = run.steps[4000..]
        .iter()
        .flat_map(|(truth, _, _)| {
            let l = Reference::at(truth.t, &rp).l;
            (12..15).map(move |j| (truth.y[j] - l).abs())
        })
        .fold(0.0f64, f64::max);
    eprintln!("largest tether length error after the freeze: {worst:.4} m");
    assert!(worst < 0.02, "{worst} m after the freeze");
}

/// A fault campaign of a few samples per kind on a short base: `summary.json` and report.md
/// hold the per-kind figures, PD and PD + SAC side by side; each sample's fault is drawn in
/// turn and recorded with its draws.
#[test]
fn a_small_fault_campaign_writes_the_figures_per_kind() {
    use campaign::{run, spec::Spec, RunOptions, Shard};
    let dir = std::env::temp_dir().join(format!("ttfs-fault-campaign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("base.toml"),
        "duration = 30.0\n[actuators]\nmax_thrust = 1.0\n",
    )
    .unwrap();
    let policies = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies")
        .canonicalize()
        .unwrap();
    std::fs::write(
        dir.join("spec.toml"),
        format!(
            "scenario = \"base.toml\"\nsamples = 10\nseed = 3\n\
             [faults]\nkinds = [\"none\", \"thruster_stuck\", \"thruster_lost\", \"reel_torque\", \
             \"length_sensor_freeze\"]\ntime = {{ uniform = [10.0, 20.0] }}\n\
             value = {{ uniform = [0.3, 0.8] }}\nfraction = {{ uniform = [0.5, 0.8] }}\n\
             [dispersion]\n\"sensors.velocity_noise\" = {{ uniform = [0.0, 0.001] }}\n\
             [arms]\npd = {{ pd_only = true, estimator = true }}\n\
             pd_sac = {{ tether_policy = \"{0}/tether.policy\", satellite_policy = \
             \"{0}/satellite.policy\", estimator = true }}\n",
            policies.display()
        ),
    )
    .unwrap();
    let spec = Spec::load(&dir.join("spec.toml")).unwrap();
    let s1 = spec.sample(1).unwrap();
    let f = s1.scenario.faults.unwrap();
    assert_eq!(f.kind.name(), "thruster_stuck");
    assert!((10.0..=20.0).contains(&f.time));
    let FaultKind::ThrusterStuck { value, .. } = f.kind else {
        unreachable!()
    };
    assert!((0.3..=0.8).contains(&value.abs()));
    assert_eq!(spec.sample(0).unwrap().scenario.faults, None);
    assert_eq!(
        spec.sample(8).unwrap().scenario.faults.unwrap().kind.name(),
        "reel_torque"
    );
    let out = dir.join("out");
    run(
        &spec,
        &RunOptions {
            out: out.clone(),
            shard: Shard::parse("0/1").unwrap(),
            jobs: 2,
            lanes: campaign::DEFAULT_LANES,
            progress: false,
            force: false,
        },
    )
    .unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let kinds = summary["faults"]["kinds"].as_object().unwrap();
    assert_eq!(kinds.len(), 5, "{kinds:?}");
    for (kind, k) in kinds {
        assert_eq!(k["samples"], 2, "{kind}");
        for arm in ["pd", "pd_sac"] {
            let a = &k["arms"][arm];
            if kind == "none" {
                assert_eq!(a["detected"], 0, "{kind} {arm}");
                assert!(a["detection_rate"].is_null());
            } else {
                // The thruster and sensor faults are found in every sample, by both arms.
                if kind != "reel_torque" {
                    assert_eq!(a["detected"], 2, "{kind} {arm}: {a}");
                }
                assert!(a["delay_max"].as_f64().is_none_or(|d| d < 10.0), "{a}");
            }
            assert_eq!(a["false_alarms"], 0, "{kind} {arm}");
        }
    }
    assert_eq!(summary["faults"]["false_alarms"]["pd_sac"], 0);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Faults"), "{md}");
    assert!(
        md.contains("| thruster_lost | 2 | pd_sac | 2 (100.0 %) |"),
        "{md}"
    );
    eprintln!(
        "{}",
        &md[md.find("## Faults").unwrap()..][..2000.min(md.len() - md.find("## Faults").unwrap())]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The largest ||r - r^d|| (all six coordinates) of the truth from `from` seconds on.
fn peak_position_error_from(run: &Run, from: f64) -> f64 {
    let rp = controller::ReferenceParams::default();
    run.steps
        .iter()
        .filter(|(truth, _, _)| truth.t >= from)
        .map(|(truth, _, _)| {
            let r = Reference::at(truth.t, &rp);
            let p = truth.positions();
            (0..6).map(|k| (p[k] - r.r[k]).powi(2)).sum::<f64>().sqrt()
        })
        .fold(0.0, f64::max)
}

/// A lost thruster (uy1, the tangent of satellite 1) under PD alone: after the detection, the
/// satellite's two tethers carry part of PD's command for the lost axis by moving their
/// reference lengths apart, and the reel command is PD's against the moved references. It
/// keeps the satellite nearer its reference than PD without it (`reallocation_gain = 0`),
/// and nothing differs before the detection.
#[test]
fn a_lost_thruster_s_command_is_carried_by_its_tethers_after_the_detection() {
    let lost = "[faults]\nkind = \"thruster_lost\"\naxis = 1\ntime = 12.0\n";
    let text = |extra: &str| {
        format!(
            "duration = 100.0\n[sensors]\nposition_noise = 0.005\nvelocity_noise = 0.0005\n\
             seed = 5\n[actuators]\nmax_thrust = 1.0\n[estimator]\nenabled = true\n{lost}\
             [fault_detection]\n{extra}"
        )
    };
    let with = Scenario::from_toml_str(&text(""), "reallocated").unwrap();
    let without =
        Scenario::from_toml_str(&text("reallocation_gain = 0.0\n"), "not-reallocated").unwrap();
    let config = with.fault_detection.unwrap();
    assert!(config.reallocation.is_on(), "on by default");
    let (a, b) = (fly_pd(&with), fly_pd(&without));
    let at = first_flag(&a, command_flags::SATELLITE_FAULT_DETECTED).unwrap();
    assert_eq!(
        Some(at),
        first_flag(&b, command_flags::SATELLITE_FAULT_DETECTED),
        "the same detection"
    );
    for k in 0..at {
        assert_eq!(
            a.steps[k].2, b.steps[k].2,
            "step {k}: the same before the detection"
        );
    }
    let gains = Gains::default();
    let rp = controller::ReferenceParams::default();
    let mut moved = 0;
    for (truth, _, c) in &a.steps[at..] {
        let flown = State::new(truth.step, truth.t, *c.estimated().unwrap());
        let r = Reference::at(truth.t, &rp);
        let mut d = controller::core::reference::Deviation::of(&flown, &r);
        let u = controller::core::pd::thrust_of(&gains, &d);
        let s =
            config
                .reallocation
                .shortening(flown.positions(), 0, 1, u[1], r.l, config.ea_over_m);
        assert_eq!(s[1], 0.0, "l23 does not touch satellite 1");
        if s[0] != 0.0 {
            moved += 1;
        }
        for (e, s) in d.length.iter_mut().zip(s) {
            *e += s;
        }
        let nu = controller::core::pd::reel_voltage_of(&gains, &d);
        for (j, (want, sent)) in nu.iter().zip(c.nu).enumerate() {
            assert!(
                (want - sent).abs() < 1e-12,
                "t = {}: reel {j}: {sent} sent, PD against the moved reference gives {want}",
                truth.t,
            );
        }
    }
    assert!(
        moved > (a.steps.len() - at) / 2,
        "the references moved: {moved} steps"
    );
    assert_eq!(
        first_flag(&a, command_flags::TETHER_FAULT_DETECTED),
        None,
        "tethers moved apart are not a reel fault"
    );
    let (pa, pb) = (
        peak_position_error_from(&a, 20.0),
        peak_position_error_from(&b, 20.0),
    );
    eprintln!("peak ||r - r^d|| from 20 s: {pa:.3} m reallocated, {pb:.3} m not");
    assert!(pa < 0.7 * pb, "{pa} against {pb}");
}

/// A frozen length sensor (l12 at 40 s) on the paper's deployment, PD alone, with and without
/// the navigation filter: once the detector finds it, the controller flies the length carried
/// on the reel speeds, and the deployment completes as the fault-free one does (the true
/// lengths within 0.1 m of it). Before the isolation a frozen reading ran PD's reel out to
/// hundreds of volts and ||l - l_d|| past its 2 m termination limit.
#[test]
fn a_frozen_length_sensor_is_isolated_and_the_deployment_completes() {
    let freeze = "[faults]\nkind = \"length_sensor_freeze\"\naxis = 0\ntime = 40.0\n";
    for filter in ["false", "true"] {
        let text = |faults: &str| format!("[estimator]\nenabled = {filter}\n{faults}");
        let faulted = Scenario::from_toml_str(&text(freeze), "frozen").unwrap();
        let healthy = Scenario::from_toml_str(&text(""), "healthy").unwrap();
        let (a, b) = (fly_pd(&faulted), fly_pd(&healthy));
        assert_eq!(a.steps.len(), b.steps.len());
        let frozen = a.steps[4000].1.y[12];
        assert!(a.steps[4000..]
            .iter()
            .all(|(_, seen, _)| seen.y[12] == frozen));
        let mut worst: f64 = 0.0;
        for ((ta, _, _), (tb, _, _)) in a.steps[4000..].iter().zip(&b.steps[4000..]) {
            for j in 12..15 {
                worst = worst.max((ta.y[j] - tb.y[j]).abs());
            }
        }
        eprintln!("filter {filter}: true lengths within {worst:.4} m of the fault-free run");
        assert!(
            worst < 0.1,
            "filter {filter}: {worst} m from the fault-free run"
        );
        assert!(
            a.report.peak_tether_error_norm < 2.0,
            "filter {filter}: ||l - l_d|| reached {}",
            a.report.peak_tether_error_norm
        );
        let end = a.steps.last().unwrap().0;
        assert!((end.y[12] - 101.0).abs() < 1.0, "l12 ends at {}", end.y[12]);
        if filter == "true" {
            // The length the controller flies, from half a second after the fault on.
            for (truth, _, c) in &a.steps[4050..] {
                let flown = c.estimated().unwrap()[12];
                assert!(
                    (flown - truth.y[12]).abs() < 1e-3,
                    "{flown} vs {}",
                    truth.y[12]
                );
            }
        }
    }
}

/// A jammed reel (l12 at 40 s) on the paper's deployment, PD alone with the filter: its speed
/// is 0 from then on, the controller finds the jam and holds the deployment at the jammed
/// length, the other two tethers stop there, and the run stays inside the termination limits
/// judged against the held reference.
#[test]
fn a_jammed_reel_holds_the_deployment_inside_the_termination_limits() {
    let text = "[estimator]\nenabled = true\n\
                [faults]\nkind = \"reel_jam\"\naxis = 0\ntime = 40.0\n";
    let s = Scenario::from_toml_str(text, "jammed").unwrap();
    let run = fly_pd(&s);
    let jammed = run.steps[4000].0.y[12];
    assert!(run.steps[4001..]
        .iter()
        .all(|(truth, _, _)| truth.y[15] == 0.0 && truth.y[12] == jammed));
    let at = first_flag(&run, command_flags::DEPLOYMENT_HELD).expect("held");
    assert!((4000..4050).contains(&at), "held at step {at}");
    assert!(run.steps[at..]
        .iter()
        .all(|(_, _, c)| c.flags & command_flags::DEPLOYMENT_HELD != 0));
    assert_eq!(first_flag(&run, command_flags::DEPLOYMENT_HELD), Some(at));
    let held = run.report.deployment_held.expect("the report says so");
    assert_eq!(held.at, at as f64 * 0.01);
    assert_eq!(held.length, jammed);
    let end = run.steps.last().unwrap().0;
    for j in 12..15 {
        assert!(
            (end.y[j] - jammed).abs() < 0.1,
            "{j}: {} vs {jammed}",
            end.y[j]
        );
    }
    assert!(run.report.peak_tether_error_norm < 2.0);
    assert!(run.report.peak_position_error_norm < 1.0);
}

/// A stuck thruster (uy2 at 0.4 m/s^2 from 12 s) on a plant with latch valves: the controller
/// closes that axis's valve in the command that carries the detection, the plant's thrust on
/// the axis reads 0 from then on (stuck before), and the report says when and where. Without
/// valves the same run closes none and the axis stays stuck.
#[test]
fn a_stuck_thruster_s_valve_closes_after_the_detection_and_the_axis_reads_0_from_then_on() {
    let text = format!(
        "duration = 30.0\n[sensors]\nposition_noise = 0.005\nvelocity_noise = 0.0005\nseed = 5\n\
         [actuators]\nmax_thrust = 1.0\nlatch_valves = true\n[estimator]\nenabled = true\n{STUCK}"
    );
    let s = Scenario::from_toml_str(&text, "valves").unwrap();
    assert!(s.actuators.latch_valves);
    assert!(
        s.fault_detection.unwrap().latch_valves,
        "the controller knows"
    );
    let run = fly(&s);
    let k0 = 1200;
    let at = first_flag(&run, command_flags::SATELLITE_FAULT_DETECTED).expect("detected");
    assert!((k0..k0 + 100).contains(&at), "detected at step {at}");
    let valve = command_flags::valve_closed(3);
    assert_eq!(first_flag(&run, command_flags::VALVES_CLOSED), Some(at));
    assert!(run.steps[at..].iter().all(|(_, _, c)| c.flags & valve != 0));
    assert!(run.steps[at..]
        .iter()
        .all(|(_, _, c)| c.flags & command_flags::VALVES_CLOSED == valve));
    assert!(run.steps[k0..at].iter().all(|(_, _, c)| c.u[3] == 0.4));
    assert!(run.steps[at..].iter().all(|(_, _, c)| c.u[3] == 0.0));
    let isolated = run.report.thruster_isolated.expect("the report says so");
    assert_eq!((isolated.at, isolated.axis), (at as f64 * 0.01, 3));
    eprintln!(
        "valves: isolated at {} s, peak ||r - r^d|| {:.3} m",
        isolated.at, run.report.peak_position_error_norm
    );

    let without = fly(&scenario(STUCK));
    assert_eq!(first_flag(&without, command_flags::VALVES_CLOSED), None);
    assert!(without.steps[k0..].iter().all(|(_, _, c)| c.u[3] == 0.4));
    assert_eq!(without.report.thruster_isolated, None);
    eprintln!(
        "no valves: peak ||r - r^d|| {:.3} m",
        without.report.peak_position_error_norm
    );
}

/// A lost ux1 at 60 s on the paper's deployment, PD alone with the filter, within the thrust
/// and voltage limits of campaigns/faults.toml: without the ride the tethers' pretension and
/// the disturbance carry satellite 1 past the 1 m limit; with `[fault_detection] ride = true`
/// the formation rides the common disturbance along x from the detection on (every command
/// says so), the run stays inside both limits judged against the reference flown, and the
/// report gives that reference's offset from the planned one.
#[test]
fn after_a_lost_thruster_the_formation_rides_the_common_disturbance_inside_the_limits() {
    let text = |ride: bool| {
        format!(
            "[estimator]\nenabled = true\n[actuators]\nmax_thrust = 1.0\nmax_voltage = 12.0\n\
             [fault_detection]\nride = {ride}\n\
             [faults]\nkind = \"thruster_lost\"\naxis = 0\ntime = 60.0\n"
        )
    };
    let plain = fly_pd(&Scenario::from_toml_str(&text(false), "lost").unwrap());
    assert!(plain.report.peak_position_error_norm > 1.0);
    assert_eq!(first_flag(&plain, command_flags::RIDES), None);
    assert_eq!(plain.report.formation_rides, None);

    let s = Scenario::from_toml_str(&text(true), "ridden").unwrap();
    assert!(s.fault_detection.unwrap().ride);
    let run = fly_pd(&s);
    let at = first_flag(&run, command_flags::SATELLITE_FAULT_DETECTED).expect("detected");
    assert_eq!(first_flag(&run, command_flags::RIDES), Some(at));
    assert!(run.steps[at..]
        .iter()
        .all(|(_, _, c)| c.flags & command_flags::RIDES == command_flags::rides(0)));
    let rides = run.report.formation_rides.expect("the report says so");
    assert_eq!((rides.at, rides.axis), (at as f64 * 0.01, 0));
    eprintln!(
        "ridden: peak ||r - r^d|| {:.3} m, ||l - l_d|| {:.3} m, offset {:.3} m; \
         without: {:.3} m",
        run.report.peak_position_error_norm,
        run.report.peak_tether_error_norm,
        rides.peak_offset,
        plain.report.peak_position_error_norm
    );
    assert!(run.report.peak_position_error_norm < 1.0);
    assert!(run.report.peak_tether_error_norm < 2.0);
    // The reference flown is metres off the planned one along x: satellite 1 drifts freely
    // along its lost axis, and the report says how far.
    assert!(rides.peak_offset.is_finite() && rides.peak_offset > 1.0);
}

/// Whether a run crossed a termination limit (Eqs. 20-21), as a campaign counts it lost.
fn lost(run: &Run) -> bool {
    run.report.peak_position_error_norm > 1.0 || run.report.peak_tether_error_norm > 2.0
}

/// docs/model.md, "What a fault leaves inside the limits", flown on each side of two bounds by
/// PD alone with the filter, within 1 m/s^2 and 12 V:
/// - a lost thruster at 60 s without the ride: the satellite must hold PD's pretension and the
///   reference's own acceleration along the lost axis by the reallocation's tension difference,
///   which acts across the tethers' bisector only. uy1 (satellite 1's tangent) is inside, ux1
///   (its radial, where the pretension pulls) beyond;
/// - uy1 stuck at 0.5 m/s^2 from 60 s, with the ride: with its latch valve closed at the
///   detection the axis is a lost one, whose formation the healthy pair's PD follows (inside);
///   without a valve the stuck thrust stays, and neither the tension-free tethers nor the
///   followed formation carry it (beyond).
///
/// Each prediction holds: inside, the run stays inside both limits; beyond, it crosses one.
#[test]
fn a_thruster_fault_inside_its_bound_is_kept_and_one_beyond_is_lost() {
    use campaign::fault_bound::bound;
    let base = "[estimator]\nenabled = true\n[actuators]\nmax_thrust = 1.0\nmax_voltage = 12.0\n";
    let cases = [
        (
            "lost uy1",
            "[fault_detection]\nride = false\n[faults]\nkind = \"thruster_lost\"\naxis = 1\ntime = 60.0\n",
            true,
        ),
        (
            "lost ux1",
            "[fault_detection]\nride = false\n[faults]\nkind = \"thruster_lost\"\naxis = 0\ntime = 60.0\n",
            false,
        ),
        (
            "stuck uy1, a valve",
            "latch_valves = true\n[fault_detection]\nride = true\n[faults]\nkind = \"thruster_stuck\"\naxis = 1\ntime = 60.0\nvalue = 0.5\n",
            true,
        ),
        (
            "stuck uy1, no valve",
            "[fault_detection]\nride = true\n[faults]\nkind = \"thruster_stuck\"\naxis = 1\ntime = 60.0\nvalue = 0.5\n",
            false,
        ),
    ];
    for (name, faults, inside) in cases {
        let s = Scenario::from_toml_str(&format!("{base}{faults}"), name).unwrap();
        let b = bound(&s).expect("a faulted scenario has a bound");
        let run = fly_pd(&s);
        eprintln!(
            "{name}: need {:.4} {} against {:.4} ({}); peak ||r - r^d|| {:.3} m, ||l - l_d|| {:.3} m",
            b.need,
            b.unit,
            b.have,
            b.what,
            run.report.peak_position_error_norm,
            run.report.peak_tether_error_norm
        );
        assert_eq!(b.inside(), inside, "{name}: {b:?}");
        assert_eq!(
            lost(&run),
            !inside,
            "{name}: the bound says inside = {inside}"
        );
    }
}

/// While the formation rides a lost axis, the reels fly PD and the ramp's steady voltage alone,
/// with the shipped policies too: from the detection on every reel command is PD's on the
/// flown state plus `ke l_d' / Dr` of the nominal model, and no learned term flies (the
/// satellite policy is off on its failing level, the tether policy while the formation
/// rides); before it the learned terms flew.
#[test]
fn while_the_formation_rides_the_reels_fly_pd_and_the_ramp_voltage_alone() {
    let text = "[estimator]\nenabled = true\n[actuators]\nmax_thrust = 1.0\nmax_voltage = 12.0\n\
                latch_valves = true\n[fault_detection]\nride = true\n\
                [faults]\nkind = \"thruster_stuck\"\naxis = 1\ntime = 26.0\nvalue = -0.9\n";
    let s = Scenario::from_toml_str(text, "ridden-sac").unwrap();
    let config = s.fault_detection.unwrap();
    let run = fly(&s);
    let at = first_flag(&run, command_flags::RIDES).expect("the formation rides");
    assert_eq!(
        first_flag(&run, command_flags::SATELLITE_FAULT_DETECTED),
        Some(at)
    );
    let gains = Gains::default();
    let rp = controller::ReferenceParams::default();
    let mut learned_before = false;
    for (k, (truth, _, c)) in run.steps.iter().enumerate() {
        let flown = State::new(truth.step, truth.t, *c.estimated().unwrap());
        let r = Reference::at(truth.t, &rp);
        let pd = controller::core::pd::reel_voltage(&gains, &flown, &r);
        let v = controller::core::ride::ramp_voltage(r.ldot, &config);
        let clip = |x: f64| x.clamp(-12.0, 12.0);
        let same = pd
            .iter()
            .zip(&c.nu)
            .all(|(a, b)| (clip(a + v) - b).abs() < 1e-9);
        if k >= at {
            assert!(
                same,
                "step {k}: PD + ramp voltage {pd:?} + {v} vs {:?}",
                c.nu
            );
            assert_eq!(c.flags & command_flags::POLICY_ACTIVE, 0, "step {k}");
        } else if c.flags & command_flags::POLICY_ACTIVE != 0 {
            learned_before = true;
        }
    }
    assert!(
        learned_before,
        "the learned terms flew before the detection"
    );
    eprintln!(
        "ridden with the policies: detected at step {at}, peak ||r - r^d|| {:.3} m",
        run.report.peak_position_error_norm
    );
}

/// campaigns/faults.toml sample 930: uy3 stuck at +0.95 m/s^2 from 23.85 s, its valve closed
/// at the detection 0.2-0.3 s later, the formation riding y. Its bound says inside: once the
/// valve is closed the lost axis needs the reference's own 0.0035 m/s^2 and the transient a
/// few decimetres. Satellite 3 sits on the -y side of the other two, and the stuck thrust and
/// the tethers' pretension leave it drifting +y at about 0.5 m/s, towards them, where a tether
/// cannot push it back: the formation follows it for the rest of the run, some 30 m. The
/// healthy pair's slow PD on the common motion once pushed them towards it (-y) all the same,
/// slackening its tethers by up to 2 m and squeezing the triangle by 3 |u| / kp2 on satellite 3,
/// growing with the offset: both arms crossed the 1 m limit (PD at 1.75 m, PD + the tether
/// policy at 1.28 m), as every arm did (docs/model.md, "What the tethers can carry across a
/// lost axis, and the ride"). That thrust is given only when it pulls the pair away from the
/// failing satellite, and the prediction holds: both stay inside both limits.
#[test]
fn a_stuck_thruster_of_the_fault_campaign_inside_its_bound_is_kept() {
    use campaign::fault_bound::bound;
    use campaign::{fly, Spec};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../campaigns");
    let spec = Spec::load(&root.join("faults.toml")).unwrap();
    let sample = spec.sample(930).unwrap();
    let s = &sample.scenario;
    let f = s.faults.expect("sample 930 flies a fault");
    assert!(
        matches!(f.kind, FaultKind::ThrusterStuck { axis: 5, value } if value > 0.9),
        "{f:?}"
    );
    let b = bound(s).expect("a faulted sample has a bound");
    assert!(b.inside(), "{b:?}");
    for name in ["pd", "pd_tether"] {
        let arm = spec.arms.iter().find(|a| a.name == name).unwrap();
        let (out, _) = fly::fly::<std::io::Sink>(arm, sample.scenario_for(arm), None).unwrap();
        let r = &out.report;
        let rides = r.formation_rides.expect("the formation rides");
        eprintln!(
            "sample 930, {name}: peak ||r - r^d|| {:.3} m, ||l - l_d|| {:.3} m, ridden {:.1} m \
             along y; {:?}",
            r.peak_position_error_norm, r.peak_tether_error_norm, rides.peak_offset, out.reasons
        );
        assert_eq!(rides.axis, 1);
        assert!(
            rides.peak_offset > 10.0,
            "{name}: the formation follows satellite 3"
        );
        assert!(
            r.peak_position_error_norm < 1.0,
            "{name}: {:?}",
            out.reasons
        );
        assert!(r.peak_tether_error_norm < 2.0, "{name}: {:?}", out.reasons);
    }
}
