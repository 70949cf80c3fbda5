//! The gateway on the controller's host: it stands where the plant stands. It joins the run
//! whose plant gateway it finds on the link, publishes the states that come over it to the
//! local controller (under this host's own prefix), and sends the controller's commands back
//! with what this host measured about them (how long it held each state, as durations).
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use msgs::frame::CommandFrame;
use msgs::ipc::clock::monotonic_ns;
use msgs::ipc::{self, bridge, Role};
use msgs::state_flags;
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::auth::{Kind, Seal};
use crate::link::{self, LinkArgs};
use crate::wire::{self, CommandMsg, Inbox, StateMsg};
use crate::{zerr, GatewayError, StopFlag};

/// `ttfs-gateway controller`.
#[derive(Debug, Clone, clap::Args)]
pub struct ControllerSideArgs {
    /// The prefix of this host's services (the one `controller run --prefix` was given).
    #[arg(long)]
    pub prefix: String,
    /// The run to join, by its prefix on the plant's host (default: the first one found).
    #[arg(long, value_name = "PREFIX")]
    pub run: Option<String>,
    /// Give up when no run (or not --run) is found within SECONDS (default: wait until a
    /// signal). `sil run-controller` gives a restarted gateway the time a run may be gone.
    #[arg(long, value_name = "SECONDS")]
    pub join_timeout: Option<f64>,
    #[command(flatten)]
    pub link: LinkArgs,
}

/// What the controller's gateway saw.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ControllerSideStats {
    /// The run joined (its prefix on the plant's host).
    pub run: String,
    /// States received, each step once: as many as the steps the plant published.
    pub states_received: u64,
    /// The plant's republications of a step's state, received marked as such (passed on to
    /// the controller, which does not answer a step twice).
    pub states_republished: u64,
    pub commands_sent: u64,
    pub states_lost: u64,
    pub out_of_order: u64,
    pub foreign_messages: u64,
    /// States without the run's tag (a peer without the link key): dropped.
    pub unauthenticated: u64,
    pub refused_peers: u64,
    /// The plant's gateway was lost (its session closed) this many times.
    pub disconnects: u64,
}

const RING: usize = 4096;

/// How long the plant's gateway may be gone (a cut link, a restart) before this side ends.
pub const GONE_AFTER: Duration = Duration::from_secs(15);

#[derive(Debug, Clone, Copy, Default)]
struct Held {
    step: u64,
    /// The latest publication of the step on this host (what the controller echoes).
    local_published_ns: u64,
    /// Its first publication here: a republished step keeps it, as the controller may answer
    /// any of the step's publications (the one it took before the others came).
    first_local_published_ns: u64,
    /// The plant's publication stamp (its host's clock), echoed back.
    remote_published_ns: u64,
    arrived_ns: u64,
}

impl Held {
    /// Whether `c` answers a publication of this step on this host: its first, its latest or
    /// one between (the clock is monotonic).
    fn answered_by(&self, c: &msgs::Command) -> bool {
        self.step == c.answers_step
            && (self.first_local_published_ns..=self.local_published_ns)
                .contains(&c.state_published_ns)
    }
}

struct Shared {
    held: Mutex<Vec<Held>>,
    final_step: AtomicU64,
    states_lost: AtomicU64,
    commands_sent: AtomicU64,
    /// The command answering the final state went out.
    finished: StopFlag,
}

/// A state received across the link, stamped with this host's clock for the local
/// controller; its stamps are held for the command that answers it, and a final state is
/// noted.
fn hold(shared: &Shared, msg: &StateMsg, arrived_ns: u64) -> msgs::State {
    let mut state = msg.frame.to_state();
    state.published_ns = monotonic_ns();
    let mut held = shared.held.lock().expect("no thread panics holding it");
    let h = &mut held[(state.step % RING as u64) as usize];
    let first = if msg.republished && h.step == state.step {
        h.first_local_published_ns
    } else {
        state.published_ns
    };
    *h = Held {
        step: state.step,
        local_published_ns: state.published_ns,
        first_local_published_ns: first,
        remote_published_ns: msg.published_ns,
        arrived_ns,
    };
    drop(held);
    if state.flags & state_flags::FINAL != 0 {
        shared.final_step.store(state.step, Ordering::Relaxed);
    }
    state
}

/// The error of a plant's gateway gone for longer than [`GONE_AFTER`].
fn plant_gone(run: &str) -> GatewayError {
    GatewayError::Usage(format!(
        "the plant's gateway of run {run} has been gone for {} s: the run ended without its \
         final state reaching this host, or the plant's host is gone",
        GONE_AFTER.as_secs()
    ))
}

/// The link's counts at the end: the states' sequence windows, foreign and unauthenticated
/// messages, commands sent, refused handshakes.
fn tally(stats: &mut ControllerSideStats, inbox: &Inbox, shared: &Shared) {
    stats.states_lost = inbox.seq.lost;
    stats.out_of_order = inbox.seq.out_of_order;
    stats.foreign_messages = inbox.foreign;
    stats.unauthenticated = inbox.unauthenticated;
    stats.commands_sent = shared.commands_sent.load(Ordering::Relaxed);
    stats.refused_peers = link::REFUSED_HANDSHAKES.load(Ordering::Relaxed);
}

/// The thread that forwards the local controller's commands across the link.
fn start_commands(
    session: &zenoh::Session,
    run: &str,
    local: &str,
    publisher: zenoh::pubsub::Publisher<'static>,
    seal: &Seal,
    shared: &Arc<Shared>,
    stop: &StopFlag,
) -> std::thread::JoinHandle<Result<(), GatewayError>> {
    let (shared, run, local, stop, session, seal) = (
        shared.clone(),
        run.to_string(),
        local.to_string(),
        stop.clone(),
        session.clone(),
        seal.clone(),
    );
    std::thread::Builder::new()
        .name("commands".into())
        .spawn(move || forward_commands(&session, &run, &local, &publisher, &seal, &shared, &stop))
        .expect("a thread can be started")
}

/// Serves the link until the answer to the plant's final state went out, or a signal.
pub fn run(
    args: &ControllerSideArgs,
    stop: &StopFlag,
) -> Result<ControllerSideStats, GatewayError> {
    let local = args.prefix.clone();
    ipc::check_prefix(&local)?;
    if let Some(r) = &args.run {
        ipc::check_prefix(r)?;
    }
    let key = link::link_key(&args.link)?;
    link::LogCounter::install();
    let session = link::open(&args.link, "controller")?;
    let mut stats = ControllerSideStats::default();
    // The controller sees a plant node as long as this gateway runs.
    let node = bridge::node_as(&local, Role::Plant)?;
    let feed = bridge::state_feed(&node, &local)?;

    let runs = session
        .liveliness()
        .declare_subscriber(wire::key("*", wire::PLANT_GATEWAY))
        .history(true)
        .wait()
        .map_err(zerr("watch for plant gateways"))?;
    let waiting = std::time::Instant::now();
    let run = loop {
        if stop.raised() {
            return Ok(stats);
        }
        if let Some(t) = args.join_timeout {
            if waiting.elapsed().as_secs_f64() > t {
                return Err(GatewayError::Usage(format!(
                    "no run {}found on the link within --join-timeout {t} s",
                    args.run.as_ref().map_or(String::new(), |r| format!("{r} "))
                )));
            }
        }
        if let Ok(Some(s)) = runs.recv_timeout(Duration::from_millis(100)) {
            if s.kind() != SampleKind::Put {
                continue;
            }
            let Some(p) = wire::prefix_of(s.key_expr().as_str(), wire::PLANT_GATEWAY) else {
                continue;
            };
            if args.run.as_ref().is_none_or(|r| *r == p) {
                break p;
            }
        }
    };
    eprintln!("ttfs-gateway: joined run {run} (local prefix {local})");
    stats.run = run.clone();
    let seal = link::seal(key.as_ref(), &run);
    let (states, publisher) = link::ends(&session, &run, Kind::State, Kind::Command)?;
    let shared = Arc::new(Shared {
        held: Mutex::new(vec![Held::default(); RING]),
        final_step: AtomicU64::new(u64::MAX),
        states_lost: AtomicU64::new(0),
        commands_sent: AtomicU64::new(0),
        finished: StopFlag::new(),
    });
    let commands = start_commands(&session, &run, &local, publisher, &seal, &shared, stop);
    let policy = crate::policy::serve_controller_side(
        &session,
        &run,
        &local,
        &seal,
        stop,
        &shared.finished,
    )?;
    let mut inbox = Inbox::new(seal.clone(), Kind::State);
    let mut lost_since: Option<std::time::Instant> = None;
    while !stop.raised() && !shared.finished.raised() && !commands.is_finished() {
        while let Ok(Some(s)) = runs.try_recv() {
            if s.key_expr().as_str() != wire::key(&run, wire::PLANT_GATEWAY) {
                continue;
            }
            if s.kind() == SampleKind::Delete {
                stats.disconnects += 1;
                lost_since = Some(std::time::Instant::now());
                eprintln!("ttfs-gateway: lost the plant's gateway");
            } else {
                lost_since = None;
            }
        }
        if lost_since.is_some_and(|t| t.elapsed() > GONE_AFTER) {
            shared.finished.raise();
            let _ = commands.join();
            return Err(plant_gone(&run));
        }
        let Some((msg, arrived_ns)) =
            inbox.next::<StateMsg>(&states, "a state", &run, Duration::from_millis(50))?
        else {
            continue;
        };
        shared.states_lost.store(inbox.seq.lost, Ordering::Relaxed);
        let state = hold(&shared, &msg, arrived_ns);
        ipc::send(&feed.state, state)?;
        bridge::notify(&feed.state_event)?;
        if msg.republished {
            stats.states_republished += 1;
        } else {
            stats.states_received += 1;
        }
    }
    shared.finished.raise();
    let r = commands
        .join()
        .unwrap_or_else(|_| Err(GatewayError::Usage("the command thread panicked".into())));
    let _ = policy.join();
    tally(&mut stats, &inbox, &shared);
    r.map(|()| stats)
}

fn forward_commands(
    session: &zenoh::Session,
    run: &str,
    local: &str,
    publisher: &zenoh::pubsub::Publisher<'_>,
    seal: &Seal,
    shared: &Shared,
    stop: &StopFlag,
) -> Result<(), GatewayError> {
    let node = ipc::aux_node(local, &format!("gateway-commands-{}", std::process::id()))?;
    let tap = bridge::command_tap(&node, local)?;
    let sender = crate::plant_side::sender_id();
    let mut seq = 0u64;
    let mut token = None;
    while !stop.raised() && !shared.finished.raised() {
        if token.is_none() && tap.controller_connected() {
            // The plant's side opens its command port (and the plant starts) on this token.
            token = Some(
                session
                    .liveliness()
                    .declare_token(wire::key(run, wire::CONTROLLER_GATEWAY))
                    .wait()
                    .map_err(zerr("declare the controller gateway's token"))?,
            );
            eprintln!("ttfs-gateway: the controller is connected");
        }
        crate::drain(&tap.command_event, &tap.command, "command", |c| {
            let h = shared.held.lock().expect("no thread panics holding it")
                [(c.answers_step % RING as u64) as usize];
            if !h.answered_by(&c) {
                // Not the answer to a state this gateway published (a stale controller's).
                return Ok(true);
            }
            let now = monotonic_ns();
            let msg = CommandMsg {
                prefix: run.to_string(),
                sender,
                seq,
                state_published_ns: h.remote_published_ns,
                held_ns: now.saturating_sub(h.arrived_ns),
                received_after_ns: c.received_ns.saturating_sub(h.arrived_ns),
                published_after_ns: c.published_ns.saturating_sub(h.arrived_ns),
                compute_ns: c.compute_ns,
                states_lost: shared.states_lost.load(Ordering::Relaxed),
                frame: CommandFrame::of(&c, 0, 0),
            };
            if let Err(e) = publisher
                .put(seal.seal(Kind::Command, wire::encode(&msg)))
                .wait()
            {
                eprintln!(
                    "ttfs-gateway: sending the command for step {}: {e}",
                    c.answers_step
                );
            }
            seq += 1;
            shared.commands_sent.fetch_add(1, Ordering::Relaxed);
            if shared.final_step.load(Ordering::Relaxed) == c.answers_step {
                eprintln!(
                    "ttfs-gateway: the answer to the plant's final state {} went out; stopping",
                    c.answers_step
                );
                shared.finished.raise();
                // Give zenoh the time to put it on the wire before the session closes.
                std::thread::sleep(Duration::from_millis(200));
                return Ok(false);
            }
            Ok(true)
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state_msg(step: u64, republished: bool) -> StateMsg {
        StateMsg {
            prefix: "ttfs-run1".into(),
            sender: 1,
            seq: 0,
            published_ns: 5,
            republished,
            frame: msgs::frame::StateFrame::of(&msgs::State::new(
                step,
                0.0,
                [0.0; msgs::STATE_DIM],
            )),
        }
    }

    fn answer(step: u64, state_published_ns: u64) -> msgs::Command {
        let mut c = msgs::Command::ZERO;
        c.answers_step = step;
        c.state_published_ns = state_published_ns;
        c
    }

    /// A lockstep plant publishes a slow step again; the controller answers the publication it
    /// took, the first as well as a later one, and that answer goes back to the plant.
    #[test]
    fn an_answer_to_any_publication_of_a_republished_step_goes_back() {
        let shared = Shared {
            held: Mutex::new(vec![Held::default(); RING]),
            final_step: AtomicU64::new(u64::MAX),
            states_lost: AtomicU64::new(0),
            commands_sent: AtomicU64::new(0),
            finished: StopFlag::new(),
        };
        let held = |step: u64| shared.held.lock().unwrap()[(step % RING as u64) as usize];
        // Each publication a little after the one before (the clock moves on).
        let publish = |step: u64, republished: bool| {
            std::thread::sleep(Duration::from_millis(1));
            hold(&shared, &state_msg(step, republished), 0).published_ns
        };
        let first = publish(7, false);
        let again = publish(7, true);
        let last = publish(7, true);
        assert!(first < again && again < last);
        let h = held(7);
        for stamp in [first, again, last] {
            assert!(h.answered_by(&answer(7, stamp)), "{stamp}: {h:?}");
        }
        assert!(!h.answered_by(&answer(7, first - 1)));
        assert!(!h.answered_by(&answer(7, last + 1)));
        assert!(!h.answered_by(&answer(8, last)));
        // A new step starts afresh, and an unmarked state of the same step does too.
        let next = publish(8, false);
        assert!(!held(8).answered_by(&answer(8, first)));
        assert!(held(8).answered_by(&answer(8, next)));
        let fresh = publish(8, false);
        assert!(!held(8).answered_by(&answer(8, next)));
        assert!(held(8).answered_by(&answer(8, fresh)));
    }
}
