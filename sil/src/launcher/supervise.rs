//! Waiting for the pair: restarts of a controller that died (up to `[sil] max_restarts`), and
//! of a gateway in the plant's place that failed,
//! SIGINT/SIGTERM passed on to both, a controller that outlives its plant stopped.
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

use super::spawn::describe;
use super::LaunchError;
use crate::os;
use crate::record::ProcessExit;

/// How long the pair may take to stop after SIGINT/SIGTERM before sil kills it.
pub const STOP_GRACE: Duration = Duration::from_secs(5);

/// How the pair ended.
pub struct Supervised {
    pub restarts: u32,
    /// One entry per controller exit: when, its pid, how it ended.
    pub controller_events: Vec<ProcessExit>,
    pub plant_status: ExitStatus,
    pub ctrl_status: ExitStatus,
    pub failures: Vec<String>,
    /// The stop signal sil received, if any.
    pub interrupted: Option<i32>,
    /// Restarts of the first process (only with a `respawn_plant`: a gateway in the plant's
    /// place), and one entry per exit of it, as `controller_events`.
    pub plant_restarts: u32,
    pub plant_events: Vec<ProcessExit>,
}

/// How to start the first process again when it dies (a gateway standing in the plant's
/// place; a plant itself is never restarted).
pub type Respawn<'a> = &'a mut dyn FnMut() -> Result<Child, LaunchError>;

/// What the supervisor knows between its polls.
struct Watch {
    max_restarts: u32,
    started: Instant,
    plant_restarts: u32,
    plant_events: Vec<ProcessExit>,
    restarts: u32,
    controller_events: Vec<ProcessExit>,
    plant_status: Option<ExitStatus>,
    ctrl_status: Option<ExitStatus>,
    failures: Vec<String>,
    interrupted: Option<i32>,
    plant_done_at: Option<Instant>,
    ctrl_termed: bool,
    interrupted_at: Option<Instant>,
    escalated: bool,
}

impl Watch {
    /// A stop signal sil received goes on to both processes (SIGTERM).
    fn pass_on_stop(&mut self, plant: &Child, ctrl: &Child) {
        if self.interrupted.is_some() {
            return;
        }
        if let Some(sig) = os::stop_signal() {
            self.interrupted = Some(sig);
            self.interrupted_at = Some(Instant::now());
            os::signal(plant.id(), libc::SIGTERM);
            if self.ctrl_status.is_none() {
                os::signal(ctrl.id(), libc::SIGTERM);
            }
        }
    }

    /// The first process's end: with `respawn_plant`, a failed one is started again (up to
    /// `max_restarts`); otherwise its end is noted.
    fn poll_plant(
        &mut self,
        plant: &mut Child,
        respawn_plant: &mut Option<Respawn>,
    ) -> Result<(), LaunchError> {
        if self.plant_status.is_some() {
            return Ok(());
        }
        let Some(st) = plant.try_wait().map_err(LaunchError::Wait)? else {
            return Ok(());
        };
        if respawn_plant.is_some() {
            self.plant_events.push(ProcessExit {
                at_s: Some(self.started.elapsed().as_secs_f64()),
                pid: plant.id(),
                status: describe(&st),
            });
        }
        match respawn_plant.as_mut() {
            Some(respawn)
                if !st.success()
                    && self.interrupted.is_none()
                    && self.plant_restarts < self.max_restarts =>
            {
                std::thread::sleep(Duration::from_millis(50));
                self.plant_restarts += 1;
                *plant = respawn()?;
            }
            _ => {
                self.plant_status = Some(st);
                self.plant_done_at = Some(Instant::now());
            }
        }
        Ok(())
    }

    /// The controller's end: one that died while the plant runs is restarted (up to
    /// `max_restarts`; past it the plant is stopped too).
    fn poll_controller(
        &mut self,
        plant: &Child,
        ctrl: &mut Child,
        refused: &mut Vec<String>,
        spawn_controller: &mut impl FnMut(&mut Vec<String>) -> Result<Child, LaunchError>,
    ) -> Result<(), LaunchError> {
        if self.ctrl_status.is_some() {
            return Ok(());
        }
        let Some(st) = ctrl.try_wait().map_err(LaunchError::Wait)? else {
            return Ok(());
        };
        self.controller_events.push(ProcessExit {
            at_s: Some(self.started.elapsed().as_secs_f64()),
            pid: ctrl.id(),
            status: describe(&st),
        });
        if st.success() || self.plant_status.is_some() || self.interrupted.is_some() {
            self.ctrl_status = Some(st);
        } else if self.restarts < self.max_restarts {
            // A short back-off, as a supervisor does; the plant flies its safe command.
            std::thread::sleep(Duration::from_millis(50));
            self.restarts += 1;
            *ctrl = spawn_controller(refused)?;
        } else {
            self.ctrl_status = Some(st);
            self.failures.push(format!(
                "the controller died ({}) and the restart limit ([sil] max_restarts = {}) is \
                 reached",
                describe(&st),
                self.max_restarts
            ));
            os::signal(plant.id(), libc::SIGTERM);
        }
        Ok(())
    }

    /// A controller that outlives its plant: SIGTERM after 3 s, SIGKILL after 6 s.
    fn stop_lingering_controller(&mut self, ctrl: &Child) {
        if let (Some(done), None) = (self.plant_done_at, self.ctrl_status) {
            let waited = done.elapsed();
            if waited > Duration::from_secs(3) && !self.ctrl_termed {
                os::signal(ctrl.id(), libc::SIGTERM);
                self.ctrl_termed = true;
            } else if waited > Duration::from_secs(6) {
                os::signal(ctrl.id(), libc::SIGKILL);
            }
        }
    }

    /// A process that sleeps through SIGTERM (a plant waiting out a 1000 s period) is killed
    /// after the grace period: a stop request always ends the run.
    fn escalate(&mut self, plant: &Child, ctrl: &Child) {
        let Some(at) = self.interrupted_at else {
            return;
        };
        if self.escalated || at.elapsed() <= STOP_GRACE {
            return;
        }
        self.escalated = true;
        for (running, pid, who) in [
            (self.plant_status.is_none(), plant.id(), "plant"),
            (self.ctrl_status.is_none(), ctrl.id(), "controller"),
        ] {
            if running {
                os::signal(pid, libc::SIGKILL);
                self.failures.push(format!(
                    "the {who} did not stop within {} s of the stop request: killed",
                    STOP_GRACE.as_secs()
                ));
            }
        }
    }
}

/// Supervises `plant` and `ctrl` until both have ended, restarting the controller with
/// `spawn_controller` when it dies while the plant runs, and, with `respawn_plant`, the first
/// process when it fails (each up to `max_restarts` times).
pub fn supervise(
    plant: &mut Child,
    mut ctrl: Child,
    max_restarts: u32,
    started: Instant,
    refused: &mut Vec<String>,
    mut spawn_controller: impl FnMut(&mut Vec<String>) -> Result<Child, LaunchError>,
    mut respawn_plant: Option<Respawn>,
) -> Result<Supervised, LaunchError> {
    let mut w = Watch {
        max_restarts,
        started,
        plant_restarts: 0,
        plant_events: Vec::new(),
        restarts: 0,
        controller_events: Vec::new(),
        plant_status: None,
        ctrl_status: None,
        failures: Vec::new(),
        interrupted: None,
        plant_done_at: None,
        ctrl_termed: false,
        interrupted_at: None,
        escalated: false,
    };
    let (plant_status, ctrl_status) = loop {
        std::thread::sleep(Duration::from_millis(5));
        w.pass_on_stop(plant, &ctrl);
        w.poll_plant(plant, &mut respawn_plant)?;
        w.poll_controller(plant, &mut ctrl, refused, &mut spawn_controller)?;
        w.stop_lingering_controller(&ctrl);
        w.escalate(plant, &ctrl);
        if let (Some(p), Some(c)) = (w.plant_status, w.ctrl_status) {
            break (p, c);
        }
    };
    Ok(Supervised {
        restarts: w.restarts,
        controller_events: w.controller_events,
        plant_status,
        ctrl_status,
        failures: w.failures,
        interrupted: w.interrupted,
        plant_restarts: w.plant_restarts,
        plant_events: w.plant_events,
    })
}
