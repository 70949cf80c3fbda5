//! The closed loop's one period, sense -> control -> actuate -> record -> advance, over one
//! plant ([`Simulation`]) or K plants integrated together ([`Lanes`]).
//!
//! Every run of the plant beside a controller flies it: `plant-sim simulate`
//! ([`super::runner`]), `plant-sim serve` in lockstep and in realtime (`super::serve`), the
//! campaigns' lanes (`campaign::fly`) and the trainer's environments. They differ
//! only in where the command comes from and what they record: their [`Pilot`].
use msgs::{Command, State};

use crate::closed_loop::scenario::Scenario;
use crate::closed_loop::sensors::Sensors;
use crate::plant::lanes::Lanes;
use crate::plant::simulation::Simulation;

/// The plants of one closed loop, lane `l` one plant's run.
pub trait Plants {
    /// How many lanes.
    fn count(&self) -> usize;
    /// Lane `l` as a scalar plant.
    fn lane(&self, l: usize) -> &Simulation;
    /// Lane `l` as a scalar plant, to apply its command ([`Simulation::actuate`]).
    fn lane_mut(&mut self, l: usize) -> &mut Simulation;
    /// Integrates each lane with `live[l]` over its period holding `applied[l]`, then its
    /// k += 1; the other lanes keep their step and state.
    fn advance(&mut self, applied: &[Command], live: &[bool]);
}

impl Plants for Simulation {
    fn count(&self) -> usize {
        1
    }

    fn lane(&self, _: usize) -> &Simulation {
        self
    }

    fn lane_mut(&mut self, _: usize) -> &mut Simulation {
        self
    }

    fn advance(&mut self, applied: &[Command], live: &[bool]) {
        if live[0] {
            Simulation::advance(self, &applied[0]);
        }
    }
}

impl Plants for Lanes {
    fn count(&self) -> usize {
        self.len()
    }

    fn lane(&self, l: usize) -> &Simulation {
        Lanes::lane(self, l)
    }

    fn lane_mut(&mut self, l: usize) -> &mut Simulation {
        Lanes::lane_mut(self, l)
    }

    fn advance(&mut self, applied: &[Command], live: &[bool]) {
        Lanes::advance(self, applied, live);
    }
}

/// The caller's part of a period: where each lane's command comes from and what is recorded.
/// `l` is the lane in every method; a method's error ends its lane with that error.
pub trait Pilot {
    /// Why a lane stopped with an error.
    type Error;

    /// Lane `l`'s true state at t_k, before the sensors read it (a realtime plant waits for
    /// the period's deadline here, and flags its safe mode in the state).
    fn sense(&mut self, _l: usize, _truth: &mut State) -> Result<(), Self::Error> {
        Ok(())
    }

    /// What the sensors report of every lane flying this period (`None`: the lane ended),
    /// before any lane's [`Pilot::command`]: a batched forward of many controllers runs here.
    fn batch(&mut self, _seen: &[Option<State>]) {}

    /// The command answering lane `l`'s measured state `seen` (its true state `truth`) into
    /// `out`, which holds the lane's last command; the caller may stamp `seen` (a served state
    /// carries its publication time). `Ok(false)`: the lane stops here, unrecorded.
    fn command(
        &mut self,
        l: usize,
        truth: &State,
        seen: &mut State,
        out: &mut Command,
    ) -> Result<bool, Self::Error>;

    /// Records lane `l`'s period: the true state at t_k, what the sensors reported, the
    /// command the plant applies over the period (after its actuators, [`Simulation::actuate`])
    /// and whether the actuator limits clipped it.
    fn record(
        &mut self,
        l: usize,
        sim: &Simulation,
        truth: &State,
        seen: &State,
        applied: &Command,
        clipped: bool,
    ) -> Result<(), Self::Error>;

    /// After lane `l`'s plant advanced one period; `Ok(false)`: the lane stops there.
    fn advanced(&mut self, _l: usize, _sim: &Simulation) -> Result<bool, Self::Error> {
        Ok(true)
    }
}

/// The plants, what their sensors report, and the lanes still flying: one closed loop.
#[derive(Debug, Clone)]
pub struct ClosedLoop<P: Plants = Simulation> {
    plants: P,
    sensors: Vec<Sensors>,
    live: Vec<bool>,
    truth: Vec<State>,
    seen: Vec<Option<State>>,
    /// Each lane's last command, as its pilot wrote it.
    commands: Vec<Command>,
    /// Each lane's last command as the plant applied it.
    applied: Vec<Command>,
}

impl ClosedLoop<Simulation> {
    /// The loop of one run of `scenario`: its plant and its `[sensors]` (with its `[faults]`).
    pub fn of(scenario: &Scenario) -> ClosedLoop<Simulation> {
        ClosedLoop::new(scenario.simulation(), vec![sensors_of(scenario)])
    }

    /// [`ClosedLoop::run`] of the one lane: Ok when the plant reached its last state or the
    /// pilot stopped the run, else the error that ended it.
    pub fn run_one<D: Pilot>(&mut self, pilot: &mut D) -> Result<(), D::Error> {
        self.run(pilot).pop().expect("one lane")
    }

    /// The plant.
    pub fn sim(&self) -> &Simulation {
        &self.plants
    }

    /// The plant, e.g. to place it elsewhere ([`Simulation::restart_at`], then
    /// [`ClosedLoop::resume`]).
    pub fn sim_mut(&mut self) -> &mut Simulation {
        &mut self.plants
    }
}

/// The sensors of one run of `scenario`: its `[sensors]` noise and its `[faults]`.
pub fn sensors_of(scenario: &Scenario) -> Sensors {
    Sensors::new(scenario.sensors).with_fault(scenario.faults.as_ref(), scenario.dt)
}

impl<P: Plants> ClosedLoop<P> {
    /// The loop of `plants`, lane `l` read by `sensors[l]`; every lane flies from its plant's
    /// current step.
    pub fn new(plants: P, sensors: Vec<Sensors>) -> ClosedLoop<P> {
        let n = plants.count();
        assert_eq!(sensors.len(), n, "one sensor set per lane");
        ClosedLoop {
            plants,
            sensors,
            live: vec![true; n],
            truth: vec![State::ZERO; n],
            seen: vec![None; n],
            commands: vec![Command::ZERO; n],
            applied: vec![Command::ZERO; n],
        }
    }

    /// The plants.
    pub fn plants(&self) -> &P {
        &self.plants
    }

    /// Lane `l`'s sensors (to read the state between periods: a state read twice at one step
    /// reports the same).
    pub fn sensors_mut(&mut self, l: usize) -> &mut Sensors {
        &mut self.sensors[l]
    }

    /// The lanes' sensors, in order (their noise memos go on to the next run).
    pub fn into_sensors(self) -> Vec<Sensors> {
        self.sensors
    }

    /// Lane `l`'s last command as the plant applied it.
    pub fn applied(&self, l: usize) -> &Command {
        &self.applied[l]
    }

    /// Lane `l` flies again from its plant's current step (after a restart).
    pub fn resume(&mut self, l: usize) {
        self.live[l] = true;
    }

    /// One period of every lane still flying. A lane ends when its plant reached its last
    /// state (recorded, not advanced), or when its pilot stopped it or failed: `ended[l]` then
    /// holds how (`Ok`: it reached its end or was stopped), and the lane flies no more.
    pub fn period<D: Pilot>(&mut self, pilot: &mut D, ended: &mut [Option<Result<(), D::Error>>]) {
        assert_eq!(ended.len(), self.live.len(), "one end per lane");
        for (l, ended) in ended.iter_mut().enumerate() {
            self.seen[l] = None;
            if !self.live[l] {
                continue;
            }
            let mut truth = self.plants.lane(l).state();
            if let Err(e) = pilot.sense(l, &mut truth) {
                self.live[l] = false;
                *ended = Some(Err(e));
                continue;
            }
            self.truth[l] = truth;
            self.seen[l] = Some(self.sensors[l].observe(&truth));
        }
        pilot.batch(&self.seen);
        for (l, ended) in ended.iter_mut().enumerate() {
            let Some(seen) = self.seen[l].as_mut() else {
                continue;
            };
            let truth = &self.truth[l];
            let end = match pilot.command(l, truth, seen, &mut self.commands[l]) {
                Ok(true) => {
                    self.applied[l] = self.commands[l];
                    let sim = self.plants.lane_mut(l);
                    let clipped = sim.actuate(&mut self.applied[l]);
                    match pilot.record(l, sim, truth, seen, &self.applied[l], clipped) {
                        Ok(()) if sim.is_done() => Some(Ok(())),
                        Ok(()) => None,
                        Err(e) => Some(Err(e)),
                    }
                }
                Ok(false) => Some(Ok(())),
                Err(e) => Some(Err(e)),
            };
            if let Some(end) = end {
                self.live[l] = false;
                *ended = Some(end);
            }
        }
        self.plants.advance(&self.applied, &self.live);
        for (l, ended) in ended.iter_mut().enumerate() {
            if !self.live[l] {
                continue;
            }
            let end = match pilot.advanced(l, self.plants.lane(l)) {
                Ok(true) => None,
                Ok(false) => Some(Ok(())),
                Err(e) => Some(Err(e)),
            };
            if let Some(end) = end {
                self.live[l] = false;
                *ended = Some(end);
            }
        }
    }

    /// Periods until every lane ended; how each one ended ([`ClosedLoop::period`]).
    pub fn run<D: Pilot>(&mut self, pilot: &mut D) -> Vec<Result<(), D::Error>> {
        let mut ended: Vec<Option<Result<(), D::Error>>> = self.live.iter().map(|_| None).collect();
        while self.live.contains(&true) {
            self.period(pilot, &mut ended);
        }
        ended.into_iter().map(|e| e.unwrap_or(Ok(()))).collect()
    }
}
