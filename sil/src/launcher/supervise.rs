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
    let mut plant_restarts: u32 = 0;
    let mut plant_events: Vec<ProcessExit> = Vec::new();
    let mut restarts: u32 = 0;
    let mut controller_events: Vec<ProcessExit> = Vec::new();
    let mut plant_status: Option<ExitStatus> = None;
    let mut ctrl_status: Option<ExitStatus> = None;
    let mut failures: Vec<String> = Vec::new();
    let mut interrupted: Option<i32> = None;
    let mut plant_done_at: Option<Instant> = None;
    let mut ctrl_termed = false;
    let mut interrupted_at: Option<Instant> = None;
    let mut escalated = false;
    loop {
        std::thread::sleep(Duration::from_millis(5));
        if interrupted.is_none() {
            if let Some(sig) = os::stop_signal() {
                interrupted = Some(sig);
                interrupted_at = Some(Instant::now());
                os::signal(plant.id(), libc::SIGTERM);
                if ctrl_status.is_none() {
                    os::signal(ctrl.id(), libc::SIGTERM);
                }
            }
        }
        if plant_status.is_none() {
            if let Some(st) = plant.try_wait().map_err(LaunchError::Wait)? {
                if respawn_plant.is_some() {
                    let at = started.elapsed().as_secs_f64();
                    plant_events.push(ProcessExit {
                        at_s: Some(at),
                        pid: plant.id(),
                        status: describe(&st),
                    });
                }
                match respawn_plant.as_mut() {
                    Some(respawn)
                        if !st.success()
                            && interrupted.is_none()
                            && plant_restarts < max_restarts =>
                    {
                        std::thread::sleep(Duration::from_millis(50));
                        plant_restarts += 1;
                        *plant = respawn()?;
                    }
                    _ => {
                        plant_status = Some(st);
                        plant_done_at = Some(Instant::now());
                    }
                }
            }
        }
        if ctrl_status.is_none() {
            if let Some(st) = ctrl.try_wait().map_err(LaunchError::Wait)? {
                let at = started.elapsed().as_secs_f64();
                controller_events.push(ProcessExit {
                    at_s: Some(at),
                    pid: ctrl.id(),
                    status: describe(&st),
                });
                if st.success() || plant_status.is_some() || interrupted.is_some() {
                    ctrl_status = Some(st);
                } else if restarts < max_restarts {
                    // A short back-off, as a supervisor does; the plant flies its safe command.
                    std::thread::sleep(Duration::from_millis(50));
                    restarts += 1;
                    ctrl = spawn_controller(refused)?;
                } else {
                    ctrl_status = Some(st);
                    failures.push(format!(
                        "the controller died ({}) and the restart limit ([sil] max_restarts = \
                         {max_restarts}) is reached",
                        describe(&st)
                    ));
                    os::signal(plant.id(), libc::SIGTERM);
                }
            }
        }
        if let (Some(done), None) = (plant_done_at, ctrl_status) {
            let waited = done.elapsed();
            if waited > Duration::from_secs(3) && !ctrl_termed {
                os::signal(ctrl.id(), libc::SIGTERM);
                ctrl_termed = true;
            } else if waited > Duration::from_secs(6) {
                os::signal(ctrl.id(), libc::SIGKILL);
            }
        }
        // A process that sleeps through SIGTERM (a plant waiting out a 1000 s period) is
        // killed after the grace period: a stop request always ends the run.
        if let (Some(at), false) = (interrupted_at, escalated) {
            if at.elapsed() > STOP_GRACE {
                escalated = true;
                for (status, pid, who) in [
                    (plant_status.is_none(), plant.id(), "plant"),
                    (ctrl_status.is_none(), ctrl.id(), "controller"),
                ] {
                    if status {
                        os::signal(pid, libc::SIGKILL);
                        failures.push(format!(
                            "the {who} did not stop within {} s of the stop request: killed",
                            STOP_GRACE.as_secs()
                        ));
                    }
                }
            }
        }
        if plant_status.is_some() && ctrl_status.is_some() {
            break;
        }
    }
    Ok(Supervised {
        restarts,
        controller_events,
        plant_status: plant_status.expect("loop ends with both"),
        ctrl_status: ctrl_status.expect("loop ends with both"),
        failures,
        interrupted,
        plant_restarts,
        plant_events,
    })
}
