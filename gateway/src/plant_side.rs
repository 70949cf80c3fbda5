//! The gateway on the plant's host: it stands where the controller stands. One thread reads
//! the plant's states (iceoryx2) and sends them onto the link; the main thread waits for the
//! controller's gateway, then publishes the commands that come back to the plant, with their
//! time stamps brought onto this host's clock, and records the link.
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use msgs::frame::StateFrame;
use msgs::ipc::clock::monotonic_ns;
use msgs::ipc::{self, bridge, Role};
use msgs::{state_flags, Command};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::auth::{Kind, Seal};
use crate::link::{self, LinkArgs};
use crate::report::{self, Gap, LinkReport, LinkRow};
use crate::wire::{self, CommandMsg, Inbox, StateMsg};
use crate::{zerr, GatewayError, StopFlag};

/// `ttfs-gateway plant`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlantSideArgs {
    /// The run's prefix on this host (the one `plant-sim serve --prefix` was given).
    #[arg(long)]
    pub prefix: String,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Run folder: link.json and link.csv go there (none written without it).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// States remembered for the commands that answer them (by step, modulo).
const RING: usize = 4096;

#[derive(Debug, Clone, Copy, Default)]
struct Sent {
    step: u64,
    published_ns: u64,
    forwarded_ns: u64,
}

struct Shared {
    sent: Mutex<Vec<Sent>>,
    /// States sent, each step once.
    states_sent: AtomicU64,
    /// The plant's republications of a step's state, sent marked as such.
    states_republished: AtomicU64,
    /// The step of the plant's final state, once it went out; `u64::MAX` before.
    final_step: AtomicU64,
    last_forwarded: AtomicU64,
    /// Ends the state thread.
    done: StopFlag,
    /// States sent and republished by the gateway's earlier incarnations in this run.
    base_states_sent: u64,
    base_states_republished: u64,
}

impl Shared {
    /// The states sent and republished so far, the earlier incarnations' with them, into
    /// `report`.
    fn count_states(&self, report: &mut LinkReport) {
        report.states_sent = self.base_states_sent + self.states_sent.load(Ordering::Relaxed);
        report.states_republished =
            self.base_states_republished + self.states_republished.load(Ordering::Relaxed);
    }
}

/// A number to tell this gateway's messages from an earlier incarnation's.
pub(crate) fn sender_id() -> u64 {
    (monotonic_ns() << 16) ^ u64::from(std::process::id())
}

/// This run's link.json as the gateway starts: what its earlier incarnations counted (read
/// back from the run folder), one more start, and how this link is protected.
fn start_report(args: &PlantSideArgs, seal: &Seal) -> LinkReport {
    let mut base = args
        .out
        .as_deref()
        .and_then(LinkReport::read)
        .unwrap_or_default();
    base.starts += 1;
    base.endpoint = args
        .link
        .listen
        .clone()
        .or(args.link.connect.clone())
        .unwrap_or_default();
    base.tls = args.link.tls.is_some();
    base.authenticated = seal.keyed();
    base.protection = link::protection(base.tls, base.authenticated).to_string();
    base
}

/// The controller's gateway went (a gap opens) or came back (the gap closes) at `at_s`.
fn note_peer(kind: SampleKind, report: &mut LinkReport, shared: &Shared, at_s: f64) {
    match kind {
        SampleKind::Delete => {
            report.disconnects += 1;
            let last = shared.last_forwarded.load(Ordering::Relaxed);
            report.gaps.push(Gap {
                lost_at_s: at_s,
                back_at_s: None,
                last_step_before: (last != u64::MAX).then_some(last),
            });
            eprintln!("ttfs-gateway: lost the controller's gateway");
        }
        SampleKind::Put => {
            if let Some(g) = report.gaps.last_mut().filter(|g| g.back_at_s.is_none()) {
                g.back_at_s = Some(at_s);
                report.reconnects += 1;
                eprintln!("ttfs-gateway: the controller's gateway is back");
            }
        }
    }
}

/// The losses so far: the earlier incarnations' (`base`) and this one's, commands as the
/// inbox's sequence windows count them, states as each sender of commands says it lost them.
fn tally(
    report: &mut LinkReport,
    base: &LinkReport,
    inbox: &Inbox,
    remote_lost: &BTreeMap<u64, u64>,
) {
    report.commands_lost = base.commands_lost + inbox.seq.lost;
    report.out_of_order = base.out_of_order + inbox.seq.out_of_order;
    report.states_lost = base.states_lost + remote_lost.values().sum::<u64>();
}

/// The command for the local plant from a command message received at `received_ns`: the
/// controller's stamps put on this host's clock (half the wire time each way) when the state
/// it answers is the one this gateway forwarded, and its row in link.csv.
fn command_of(
    msg: &CommandMsg,
    received_ns: u64,
    shared: &Shared,
    csv: Option<&mut std::io::BufWriter<std::fs::File>>,
) -> Command {
    let step = msg.frame.answers_step;
    let sent = {
        let ring = shared.sent.lock().expect("no thread panics holding it");
        let s = ring[(step % RING as u64) as usize];
        (s.step == step && s.published_ns == msg.state_published_ns).then_some(s)
    };
    let mut c = Command::ZERO;
    msg.frame.write_into(&mut c);
    c.state_published_ns = msg.state_published_ns;
    c.compute_ns = msg.compute_ns;
    match sent {
        Some(s) => {
            let row = LinkRow {
                step,
                state_published_ns: s.published_ns,
                forwarded_ns: s.forwarded_ns,
                command_received_ns: received_ns,
                remote_held_ns: msg.held_ns,
            };
            // The controller's stamps on this host's clock: half the wire time each way.
            let arrived = s.forwarded_ns + row.round_trip_ns() / 2;
            c.received_ns = arrived + msg.received_after_ns;
            c.published_ns = arrived + msg.published_after_ns;
            if let Some(w) = csv {
                let _ = row.write(w);
            }
        }
        None => {
            c.received_ns = received_ns;
            c.published_ns = received_ns;
        }
    }
    c
}

/// Serves the link until the plant's final state is answered or a signal.
pub fn run(args: &PlantSideArgs, stop: &StopFlag) -> Result<LinkReport, GatewayError> {
    let prefix = args.prefix.clone();
    ipc::check_prefix(&prefix)?;
    let key = link::link_key(&args.link)?;
    let seal = link::seal(key.as_ref(), &prefix);
    link::LogCounter::install();
    let session = link::open(&args.link, "plant")?;
    let started = Instant::now();
    let base = start_report(args, &seal);
    let base_refused = base.refused_peers;
    let mut csv = match &args.out {
        Some(o) => Some(report::open_csv(o).map_err(|source| GatewayError::Io {
            path: o.join(msgs::folder::run::LINK_CSV).display().to_string(),
            source,
        })?),
        None => None,
    };
    let sender = sender_id();
    let _token = session
        .liveliness()
        .declare_token(wire::key(&prefix, wire::PLANT_GATEWAY))
        .wait()
        .map_err(zerr("declare the plant gateway's token"))?;
    let peers = session
        .liveliness()
        .declare_subscriber(wire::key(&prefix, wire::CONTROLLER_GATEWAY))
        .history(true)
        .wait()
        .map_err(zerr("watch the controller gateway's token"))?;
    let (commands, publisher) = link::ends(&session, &prefix, Kind::Command, Kind::State)?;
    let shared = Arc::new(Shared {
        sent: Mutex::new(vec![Sent::default(); RING]),
        states_sent: AtomicU64::new(0),
        states_republished: AtomicU64::new(0),
        final_step: AtomicU64::new(u64::MAX),
        last_forwarded: AtomicU64::new(u64::MAX),
        done: StopFlag::new(),
        base_states_sent: base.states_sent,
        base_states_republished: base.states_republished,
    });
    let policy = crate::policy::PlantPolicyBridge::start(&session, &prefix, stop, &seal, sender)?;
    let states = {
        let (shared, prefix, stop, seal) =
            (shared.clone(), prefix.clone(), stop.clone(), seal.clone());
        std::thread::Builder::new()
            .name("states".into())
            .spawn(move || forward_states(&prefix, sender, &seal, &publisher, &shared, &stop))
            .expect("a thread can be started")
    };

    // The plant starts once a controller is connected: that is once the command notifier
    // exists, so it is made only when the controller's side is there.
    let mut report = base.clone();
    let mut connected = false;
    while !connected {
        if stop.raised() || states.is_finished() {
            return finish(states, &shared, policy, report, args, base_refused);
        }
        if let Ok(Some(s)) = peers.recv_timeout(Duration::from_millis(100)) {
            connected = s.kind() == SampleKind::Put;
        }
        // The refused peers are in link.json while the plant still waits.
        write_report(args, &report, base_refused);
    }
    eprintln!("ttfs-gateway: the controller's gateway is there; the plant may start");
    let node = bridge::node_as(&prefix, Role::Controller)?;
    let feed = bridge::command_feed(&node, &prefix)?;
    // Commands are taken only from the peer holding the run's key (on a keyed link), each
    // sender's numbers in their own window.
    let mut inbox = Inbox::new(seal.clone(), Kind::Command);
    let mut remote_lost: BTreeMap<u64, u64> = BTreeMap::new();
    let mut last_command: Option<Instant> = None;
    let mut last_written = Instant::now();
    let at = |i: Instant| i.duration_since(started).as_secs_f64();
    loop {
        if stop.raised() || states.is_finished() {
            break;
        }
        while let Ok(Some(s)) = peers.try_recv() {
            note_peer(s.kind(), &mut report, &shared, at(Instant::now()));
        }
        if last_written.elapsed() > Duration::from_secs(1) {
            write_report(args, &report, base_refused);
            last_written = Instant::now();
        }
        let next =
            inbox.next::<CommandMsg>(&commands, "a command", &prefix, Duration::from_millis(50));
        report.foreign_messages = base.foreign_messages + inbox.foreign;
        report.unauthenticated = base.unauthenticated + inbox.unauthenticated;
        let Some((msg, received_ns)) = next? else {
            continue;
        };
        remote_lost.insert(msg.sender, msg.states_lost);
        let step = msg.frame.answers_step;
        let c = command_of(&msg, received_ns, &shared, csv.as_mut());
        ipc::send(&feed.command, c)?;
        bridge::notify(&feed.command_event)?;
        report.commands_received += 1;
        let now = Instant::now();
        if let Some(l) = last_command {
            report.longest_silence_s = report
                .longest_silence_s
                .max(now.duration_since(l).as_secs_f64());
        }
        last_command = Some(now);
        tally(&mut report, &base, &inbox, &remote_lost);
        shared.count_states(&mut report);
        if shared.final_step.load(Ordering::Relaxed) == step {
            eprintln!("ttfs-gateway: the plant's final state {step} is answered; stopping");
            break;
        }
    }
    if let Some(mut w) = csv {
        use std::io::Write as _;
        let _ = w.flush();
    }
    tally(&mut report, &base, &inbox, &remote_lost);
    finish(states, &shared, policy, report, args, base_refused)
}

fn write_report(args: &PlantSideArgs, report: &LinkReport, base_refused: u64) {
    if let Some(o) = &args.out {
        let mut r = report.clone();
        r.refused_peers = base_refused + link::REFUSED_HANDSHAKES.load(Ordering::Relaxed);
        if let Err(e) = r.write(o) {
            eprintln!(
                "ttfs-gateway: writing {}: {e}",
                o.join(msgs::folder::run::LINK).display()
            );
        }
    }
}

fn finish(
    states: std::thread::JoinHandle<Result<(), GatewayError>>,
    shared: &Shared,
    policy: crate::policy::PlantPolicyBridge,
    mut report: LinkReport,
    args: &PlantSideArgs,
    base_refused: u64,
) -> Result<LinkReport, GatewayError> {
    shared.done.raise();
    let r = states
        .join()
        .unwrap_or_else(|_| Err(GatewayError::Usage("the state thread panicked".into())));
    let (pushes, failures) = policy.stop();
    report.policy_pushes += pushes;
    report.policy_push_failures += failures;
    report.refused_peers = base_refused + link::REFUSED_HANDSHAKES.load(Ordering::Relaxed);
    shared.count_states(&mut report);
    write_report(args, &report, base_refused);
    r.map(|()| report)
}

fn forward_states(
    prefix: &str,
    sender: u64,
    seal: &Seal,
    publisher: &zenoh::pubsub::Publisher<'_>,
    shared: &Shared,
    stop: &StopFlag,
) -> Result<(), GatewayError> {
    let node = ipc::aux_node(prefix, &format!("gateway-states-{}", std::process::id()))?;
    let tap = bridge::state_tap(&node, prefix)?;
    let mut seq = 0u64;
    // The step of the state sent last: the plant publishes a step's state again only while it
    // waits for its answer, so a state of the same step is a republication. (A restarted
    // gateway sends its first state unmarked, whatever its predecessor sent.)
    let mut last_step = None;
    while !stop.raised() && !shared.done.raised() {
        crate::drain(&tap.state_event, &tap.state, "state", |s| {
            let republished = last_step == Some(s.step);
            last_step = Some(s.step);
            let msg = StateMsg {
                prefix: prefix.to_string(),
                sender,
                seq,
                published_ns: s.published_ns,
                republished,
                frame: StateFrame::of(&s),
            };
            let bytes = seal.seal(Kind::State, wire::encode(&msg));
            let forwarded_ns = monotonic_ns();
            shared.sent.lock().expect("no thread panics holding it")
                [(s.step % RING as u64) as usize] = Sent {
                step: s.step,
                published_ns: s.published_ns,
                forwarded_ns,
            };
            if let Err(e) = publisher.put(bytes).wait() {
                // The session is being closed (the link is down): the state is lost, as it
                // would be on the wire; the sequence number tells the other side.
                eprintln!("ttfs-gateway: sending state {}: {e}", s.step);
            }
            seq += 1;
            if republished {
                shared.states_republished.fetch_add(1, Ordering::Relaxed);
            } else {
                shared.states_sent.fetch_add(1, Ordering::Relaxed);
            }
            shared.last_forwarded.store(s.step, Ordering::Relaxed);
            if s.flags & state_flags::FINAL != 0 {
                shared.final_step.store(s.step, Ordering::Relaxed);
            }
            Ok(true)
        })?;
    }
    Ok(())
}
