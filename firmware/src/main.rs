//! The ttfs controller as bare-metal firmware for QEMU's `mps2-an386` (Cortex-M4F).
//!
//! At boot it paints the stack, decodes the two policy files embedded at build time (see
//! build.rs) with the same `msgs::policy` decoder and `Mlp::load` checks as the std
//! controller, and activates them. Then it answers frames from the host (`msgs::frame`, one in
//! each Ethernet frame of the board's LAN9220: board.rs): each state with exactly one
//! `Controller::step` and the command it computed (with the navigation filter's estimate and
//! its share of the instructions when the filter is on), each request with a report. The host
//! configures the core at start (`Request::Configure`: the run's controller setup, read by
//! `controller_core::configure` as on the host: mode, gains, reference, navigation filter, fault
//! detector); a refused configuration is answered with the key and its value in the report. A
//! refused frame and a state the core refuses (non-finite) are answered by nothing.
//!
//! No heap: the policy buffers are statics sized for the shipped 64-64 networks
//! ([`TETHER_CAPACITY`], [`SATELLITE_CAPACITY`]); a larger policy is refused at boot with the
//! core's `LoadError::Capacity` text in every report. All unsafe code of the PIL build is here
//! (registers, linker symbols, the static buffers); the core keeps `forbid(unsafe_code)`.
#![no_std]
#![no_main]

mod board;

use controller_core::configure::{configure, Configured};
use controller_core::monitor::MonitorConfig;
use controller_core::normalise::{
    SATELLITE_ACT_DIM, SATELLITE_OBS_MAX, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use controller_core::policy::{Held, Mlp, SatelliteMlpOf, TetherMlpOf};
use controller_core::AnyPolicy;
use controller_core::{Controller, ControllerConfig, Gains, Mode, ReferenceParams};
use cortex_m_rt::entry;
use msgs::frame::{self, CommandFrame, Decoder, Frame, Report, Request, MAX_FRAME};
use msgs::policy::{check_trust, decode_for, heapless, KeyId, Role, PUBLIC_KEY_LEN};
use msgs::Command;

/// Parameters of `in -> 64 -> 64 -> out`.
const fn mlp64(inputs: usize, outputs: usize) -> usize {
    (inputs + 1) * 64 + (64 + 1) * 64 + (64 + 1) * outputs
}

/// Tether policy capacity: 18 -> 64 -> 64 -> 3, the shipped network (5 571 parameters).
pub const TETHER_CAPACITY: usize = mlp64(18, 3);
/// Satellite policy capacity: 36 -> 64 -> 64 -> 6, the shipped network (6 918 parameters).
pub const SATELLITE_CAPACITY: usize = mlp64(36, 6);

/// The embedded policy files (empty: that agent flies PD only).
static TETHER_FILE: &[u8] = include_bytes!(env!("TTFS_TETHER_POLICY_FILE"));
static SATELLITE_FILE: &[u8] = include_bytes!(env!("TTFS_SATELLITE_POLICY_FILE"));
/// The public key the embedded policies must be signed with (build.rs, `TTFS_TRUST_KEY`);
/// empty: none, the policies are not checked for a signature.
static TRUST_KEY: &[u8] = include_bytes!(env!("TTFS_TRUST_KEY_FILE"));

static mut TETHER_BUF: [f32; TETHER_CAPACITY] = [0.0; TETHER_CAPACITY];
static mut SATELLITE_BUF: [f32; SATELLITE_CAPACITY] = [0.0; SATELLITE_CAPACITY];

type Ctl = Controller<TETHER_CAPACITY, SATELLITE_CAPACITY>;
type Tether = TetherMlpOf<TETHER_CAPACITY>;
type Satellite = SatelliteMlpOf<SATELLITE_CAPACITY>;
type Text = heapless::String<{ frame::REPORT_TEXT_LEN }>;

#[entry]
fn main() -> ! {
    board::paint_stack();
    board::timer_start();
    let instructions_per_tick = board::instructions_per_tick();
    let mut boot = boot(instructions_per_tick);

    // `controller run`'s default configuration until the host sends the run's
    // (`Request::Configure`): PD gains and reference at their defaults, the monitor at its 1 s
    // default.
    let mut ctl = Ctl::with_capacity(ControllerConfig {
        mode: Mode::Pd,
        gains: Gains::default(),
        reference: ReferenceParams::default(),
        estimator: None,
    });
    ctl.set_monitor(MonitorConfig::default());
    fly(&mut ctl, &mut boot.tether, &mut boot.satellite, true, true);

    let mut config_error = Text::new();
    let mut decoder = Decoder::new();
    let mut out = [0u8; MAX_FRAME];
    let mut rx = board::Packet::new();
    let mut tx = board::Packet::new();
    let mut steps = 0u64;
    // The link comes up once the policies are in: the host asks for the boot report until
    // it gets one.
    board::link_init();
    loop {
        for &byte in board::link_receive(&mut rx) {
            let frame = match decoder.push(byte) {
                None | Some(Err(_)) => continue,
                Some(Ok(f)) => f,
            };
            let reply = match frame {
                Frame::State(s) => {
                    match answer_state(&mut ctl, &s.to_state(), instructions_per_tick) {
                        Some(command) => {
                            steps += 1;
                            command
                        }
                        None => continue,
                    }
                }
                Frame::Request(r) => {
                    serve_request(&mut ctl, &mut boot, &mut config_error, &r);
                    let (stack_used, stack_size) = board::stack_use();
                    Frame::Report(Report {
                        steps,
                        stack_used,
                        stack_size,
                        bad_frames: decoder.bad_frames(),
                        tether_hash: boot.tether_hash,
                        satellite_hash: boot.satellite_hash,
                        policy_hash: ctl.policy_hash(),
                        instructions_per_tick,
                        error: boot.error.clone(),
                        config_version: msgs::config::VERSION,
                        config_error: config_error.clone(),
                        estimator_on: ctl.estimator().is_some(),
                        fault_detector_on: ctl.fault_detector().is_some(),
                        trust_key_id: boot.trust_key_id,
                        verify_instructions: boot.verify_instructions,
                    })
                }
                Frame::Command(_) | Frame::Report(_) => {
                    decoder.count_unexpected();
                    continue;
                }
            };
            if let Ok(n) = frame::encode(&reply, &mut out) {
                board::link_send(&mut tx, &out[..n]);
            }
        }
    }
}

/// What boot found: the embedded policies, loaded (each flies PD only when refused), and what
/// every report says of them.
struct Boot {
    tether: Option<Tether>,
    satellite: Option<Satellite>,
    /// The first refusal of an embedded policy (empty: none).
    error: Text,
    tether_hash: u32,
    satellite_hash: u32,
    trust_key_id: Option<[u8; 8]>,
    /// What checking the embedded policies' signatures took.
    verify_instructions: u64,
}

/// Loads the embedded policies into the static buffers (checked with the trusted key when
/// there is one).
fn boot(instructions_per_tick: u32) -> Boot {
    // SAFETY: `boot` runs once, from `main`, which never returns, and nothing else names these
    // statics, so these are the only references to them for the rest of the program.
    let (tbuf, sbuf) = unsafe {
        (
            &mut *core::ptr::addr_of_mut!(TETHER_BUF),
            &mut *core::ptr::addr_of_mut!(SATELLITE_BUF),
        )
    };
    let mut error = Text::new();
    let trust: Option<&[u8; PUBLIC_KEY_LEN]> = TRUST_KEY.try_into().ok();
    let mut verify_ticks = 0u32;
    let tether = load::<TETHER_OBS_DIM, TETHER_ACT_DIM, TETHER_CAPACITY>(
        TETHER_FILE,
        Held::Static(tbuf),
        trust,
        &mut verify_ticks,
        &mut error,
    );
    let satellite = load::<SATELLITE_OBS_MAX, SATELLITE_ACT_DIM, SATELLITE_CAPACITY>(
        SATELLITE_FILE,
        Held::Static(sbuf),
        trust,
        &mut verify_ticks,
        &mut error,
    );
    let verify_instructions = u64::from(verify_ticks) * u64::from(instructions_per_tick);
    let trust_key_id = trust.map(|k| KeyId::of(k).0);
    let (tether_hash, satellite_hash) = (
        tether.as_ref().map_or(0, Mlp::hash),
        satellite.as_ref().map_or(0, Mlp::hash),
    );
    Boot {
        tether,
        satellite,
        error,
        tether_hash,
        satellite_hash,
        trust_key_id,
        verify_instructions,
    }
}

/// Steps the core on `state` and gives the command frame, with the step's instructions and
/// the navigation filter's share; `None` when the core refuses the state (it is answered by
/// nothing).
fn answer_state(ctl: &mut Ctl, state: &msgs::State, instructions_per_tick: u32) -> Option<Frame> {
    let mut command = Command::ZERO;
    // With the filter on, its part is timed alone first, on what the step takes in (an
    // isolated length sensor's reading replaced: the fault detector); the step then flies the
    // estimate it made (the same state is taken in once).
    let t0 = board::timer_now();
    let filtered = ctl.estimator().is_some() && {
        let seen = ctl.fault_detector().and_then(|d| d.isolated(state));
        ctl.estimate_state(seen.as_ref().unwrap_or(state)).is_ok()
    };
    let t1 = board::timer_now();
    let stepped = ctl.step(state, &mut command);
    let t2 = board::timer_now();
    if stepped.is_err() {
        return None;
    }
    let ticks = board::ticks_between(t0, t2);
    let filter_ticks = if filtered {
        board::ticks_between(t0, t1)
    } else {
        0
    };
    Some(Frame::Command(CommandFrame::of(
        &command,
        ticks.saturating_mul(instructions_per_tick),
        filter_ticks.saturating_mul(instructions_per_tick),
    )))
}

/// Does what a request asks before its report: fly the chosen policies, or configure the
/// core anew (a refused configuration's key and value go into `config_error`).
fn serve_request(ctl: &mut Ctl, boot: &mut Boot, config_error: &mut Text, r: &Request) {
    match r {
        Request::Policies {
            tether: t,
            satellite: s,
        } => fly(ctl, &mut boot.tether, &mut boot.satellite, *t, *s),
        Request::Configure(message) => {
            config_error.clear();
            match configure(message) {
                Ok(c) => reconfigure(ctl, &mut boot.tether, &mut boot.satellite, &c),
                Err(e) => {
                    use core::fmt::Write;
                    let _ = write!(Truncating(config_error), "{e}");
                }
            }
        }
        Request::Report => {}
    }
}

/// Decodes and loads one embedded policy file as the std controller does
/// (`msgs::policy::decode_for`, with a trusted key `msgs::policy::check_trust`, then
/// `Mlp::load` and its behavioural check); on a refusal the reason goes into `error` and the
/// agent flies PD only. The signature check's ticks are added to `verify_ticks`.
fn load<const IN: usize, const OUT: usize, const P: usize>(
    file: &'static [u8],
    buf: Held<[f32; P]>,
    trust: Option<&[u8; PUBLIC_KEY_LEN]>,
    verify_ticks: &mut u32,
    error: &mut Text,
) -> Option<Mlp<IN, OUT, P>> {
    use core::fmt::Write;
    let mut m = Mlp::<IN, OUT, P>::new(buf);
    if file.is_empty() {
        return Some(m);
    }
    let role: Role = Mlp::<IN, OUT, P>::ROLE;
    let view = match decode_for(file, role) {
        Ok(v) => v,
        Err(e) => {
            if error.is_empty() {
                // Cut at the text's room: the head says what was refused and why.
                let _ = write!(Truncating(error), "{e}");
            }
            return Some(m);
        }
    };
    if let Some(key) = trust {
        let t0 = board::timer_now();
        let checked = check_trust(&view, key, None);
        *verify_ticks = verify_ticks.saturating_add(board::ticks_between(t0, board::timer_now()));
        if let Err(e) = checked {
            if error.is_empty() {
                let _ = write!(Truncating(error), "{role}: {e}");
            }
            return Some(m);
        }
    }
    if let Err(e) = m.load(&view) {
        if error.is_empty() {
            let _ = write!(Truncating(error), "{e}");
        }
    }
    Some(m)
}

/// Makes the controller fly the loaded policies chosen by `tether` and `satellite` (PD only
/// for the others) from the next step on.
fn fly(
    ctl: &mut Ctl,
    tether: &mut Option<Tether>,
    satellite: &mut Option<Satellite>,
    fly_tether: bool,
    fly_satellite: bool,
) {
    let (t, s) = ctl.deactivate();
    if t.is_some() {
        *tether = t;
    }
    if s.is_some() {
        *satellite = s;
    }
    if fly_tether {
        if let Some(m) = tether.take() {
            if let Some(AnyPolicy::Tether(back)) = ctl.activate(AnyPolicy::Tether(m)) {
                *tether = Some(back);
            }
        }
    }
    if fly_satellite {
        if let Some(m) = satellite.take() {
            if let Some(AnyPolicy::Satellite(back)) = ctl.activate(AnyPolicy::Satellite(m)) {
                *satellite = Some(back);
            }
        }
    }
}

/// A fresh core configured by `c` in place of `ctl` (the monitor at its default), flying the
/// policies `ctl` flew.
fn reconfigure(
    ctl: &mut Ctl,
    tether: &mut Option<Tether>,
    satellite: &mut Option<Satellite>,
    c: &Configured,
) {
    let flying = (
        ctl.tether_policy().is_some(),
        ctl.satellite_policy().is_some(),
    );
    let (t, s) = ctl.deactivate();
    if t.is_some() {
        *tether = t;
    }
    if s.is_some() {
        *satellite = s;
    }
    *ctl = c.controller();
    ctl.set_monitor(MonitorConfig::default());
    fly(ctl, tether, satellite, flying.0, flying.1);
}

/// A `fmt::Write` into a fixed string that drops what does not fit.
struct Truncating<'a>(&'a mut Text);

impl core::fmt::Write for Truncating<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for c in s.chars() {
            if self.0.push(c).is_err() {
                break;
            }
        }
        Ok(())
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Silence: the host's timeout and the plant's silence handling take it from here.
    loop {
        board::wait_for_interrupt();
    }
}
