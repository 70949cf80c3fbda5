//! The safety monitor's effort bound (`controller::core::monitor`): its default is set from
//! PD's peak running effort on the shipped deployment, which this measures again, and the
//! shipped policies fly within it there, so the bound never trips them.
use std::path::Path;

use controller::core::monitor::{
    MonitorConfig, EFFORT_STEPS, PD_SATELLITE_EFFORT, PD_TETHER_EFFORT,
};
use controller::Controller;
use msgs::policy::Role;
use msgs::{Command, State};
use plant_sim::closed_loop::control::ControlStep;
use plant_sim::closed_loop::policies::{plan_policies_in_process, PolicyArgs};
use plant_sim::closed_loop::runner::{run_in_process, run_in_process_observed, Recorder};
use plant_sim::closed_loop::scenario::Scenario;

fn shipped() -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/deployment.toml"))
        .unwrap()
}

/// The controller, recording each level's peak running effort as the monitor sees it.
struct Watched {
    c: Controller,
    peak: [f64; 2],
}

impl ControlStep for Watched {
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), controller::StepError> {
        self.c.control(seen, out)?;
        let m = self.c.monitor();
        self.peak[0] = self.peak[0].max(m.effort(Role::Tether));
        self.peak[1] = self.peak[1].max(m.effort(Role::Satellite));
        Ok(())
    }
}

#[test]
fn the_default_bound_comes_from_pds_peak_effort_on_the_shipped_deployment() {
    // PD alone: the running RMS of its commands, with the monitor's weighting.
    let s = shipped();
    let mut c = s.controller();
    let mut rec = Recorder::<std::io::Sink>::new(&s, None, 1).unwrap();
    let (mut e, mut peak) = ([0.0f64; 2], [0.0f64; 2]);
    run_in_process_observed(&s, &mut c, &mut rec, |v| {
        let c = v.applied;
        let sq = [
            c.nu.iter().map(|x| x * x).sum::<f64>(),
            c.u.iter().map(|x| x * x).sum::<f64>(),
        ];
        for k in 0..2 {
            e[k] += (sq[k] - e[k]) / EFFORT_STEPS as f64;
            peak[k] = peak[k].max(e[k].sqrt());
        }
    })
    .unwrap();
    eprintln!(
        "PD's peak running effort: tether {:.4} V, satellite {:.4} m/s^2",
        peak[0], peak[1]
    );
    assert!((peak[0] - PD_TETHER_EFFORT).abs() < 0.01, "{peak:?}");
    assert!((peak[1] - PD_SATELLITE_EFFORT).abs() < 0.01, "{peak:?}");
}

#[test]
fn the_shipped_policies_fly_within_the_effort_bound_on_the_shipped_deployment() {
    let s = shipped();
    let plan = plan_policies_in_process(&PolicyArgs::default(), &s).unwrap();
    assert!(plan.tether.is_some() && plan.satellite.is_some());
    let mut c = plan.in_process_controller(&s).unwrap();
    let bound = MonitorConfig::default();
    c.set_monitor(bound);
    let mut w = Watched { c, peak: [0.0; 2] };
    let mut rec = Recorder::<std::io::Sink>::new(&s, None, 1).unwrap();
    run_in_process(&s, &mut w, &mut rec).unwrap();
    let report = rec.finish().unwrap().0;
    eprintln!(
        "peak running effort of the shipped learned terms: tether {:.3} V (bound {:.3}), \
         satellite {:.3} m/s^2 (bound {:.3})",
        w.peak[0], bound.max_tether_effort, w.peak[1], bound.max_satellite_effort
    );
    assert_eq!(report.monitor_tripped_at, None);
    assert_eq!(w.c.monitor().trip(), None);
    assert!(
        w.peak[0] > 0.0 && w.peak[1] > 0.0,
        "both learned terms flew"
    );
}
