//! The live view: the run's channels served over the Foxglove WebSocket protocol
//! (`foxglove.websocket.v1`), read-only, on a loopback address.
//!
//! The recorder hands each step's messages to [`Feed::send`], which never waits: it tries one
//! bounded queue and counts the step as dropped when the queue is full. A thread of its own
//! passes the steps to each connected viewer's bounded queue; each viewer has a thread that
//! writes them to its socket, so a slow or vanished viewer costs the others and the control
//! loop nothing. A viewer may subscribe and unsubscribe; anything else it sends (a client
//! publish, a parameter or service request, a malformed message) is ignored, answered with a
//! warning status and counted ([`LiveStats::ignored_client_messages`]).
//!
//! No viewer can hurt the run: the server holds at most [`MAX_CONNECTIONS`] connections (one
//! beyond gets a 503 and is closed at once, before it costs a thread), each must finish its
//! handshake within [`HANDSHAKE_TIMEOUT`], may send messages of at most [`MAX_MESSAGE_BYTES`]
//! and hold at most [`MAX_SUBSCRIPTIONS`], and the queued steps take at most
//! [`MAX_QUEUED_BYTES`]. When a flood of connections ends, the server serves again.
//!
//! The crates.io `foxglove` SDK serves this protocol too, but brings tokio and the C builds of
//! zstd and lz4, which this workspace does not have; this server is over `tungstenite`'s
//! blocking sockets: this file (the feed and the connections), [`viewer`] (one viewer) and
//! [`subscriptions`].
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rustix::thread::CpuSet;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::{Message, Topic};

mod subscriptions;
mod viewer;

pub use viewer::RUN_ENDED;

/// The subprotocol a viewer must ask for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The address `--live` serves on when given none.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Connections the server holds at once, viewers and handshakes in progress together; one
/// beyond is answered 503 and closed without a thread. Far under any descriptor limit, so the
/// plant's own files always open.
pub const MAX_CONNECTIONS: usize = 16;
/// Time a connection has to complete its WebSocket handshake before it is closed.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(3);
/// The largest message (and frame) a viewer may send; a larger one closes it (status 1009).
pub const MAX_MESSAGE_BYTES: usize = 64 << 10;
/// Subscriptions one viewer may hold (the log has 11 channels).
pub const MAX_SUBSCRIPTIONS: usize = 64;
/// Bytes of steps queued for the viewers at most; beyond, steps are dropped (counted).
pub const MAX_QUEUED_BYTES: usize = 32 << 20;
/// Steps the feed queue holds before it drops (about 40 s of a 100 Hz run).
const FEED_STEPS: usize = 4096;
/// Steps a viewer's queue holds before that viewer loses steps (10 s of a 100 Hz run).
const CLIENT_STEPS: usize = 1024;
/// A viewer thread's stack.
const CLIENT_STACK: usize = 256 << 10;

/// `ADDR` of `--live ADDR`: a socket address on a loopback interface.
pub fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    live_addr(text).map_err(|e| e.to_string())
}

/// `--live`'s address, checked: an IP:PORT on the loopback interface.
pub fn live_addr(text: &str) -> Result<SocketAddr, LiveError> {
    let addr: SocketAddr = text
        .parse()
        .map_err(|_| LiveError::NotAnAddress(text.to_string()))?;
    if !addr.ip().is_loopback() {
        return Err(LiveError::NotLoopback(text.to_string()));
    }
    Ok(addr)
}

/// Why the live view could not start.
#[derive(Debug)]
pub enum LiveError {
    /// `--live` is not an IP:PORT.
    NotAnAddress(String),
    /// `--live` is not on the loopback interface.
    NotLoopback(String),
    /// The address could not be bound.
    Bind {
        addr: SocketAddr,
        error: std::io::Error,
    },
    /// A thread of the live view could not start.
    Thread(std::io::Error),
}

impl std::fmt::Display for LiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LiveError::NotAnAddress(text) => write!(
                f,
                "--live {text} is not an address: give IP:PORT on the loopback interface, e.g. \
                 {DEFAULT_ADDR} or [::1]:8765"
            ),
            LiveError::NotLoopback(text) => write!(
                f,
                "--live {text} is not allowed: the live view serves on a loopback address only \
                 (127.0.0.0/8 or [::1]); to watch from another machine, forward the port over \
                 SSH (ssh -L 8765:127.0.0.1:8765 HOST)"
            ),
            LiveError::Bind { addr, error } => write!(
                f,
                "the live view cannot listen on {addr}: {error} (another run's --live, or give \
                 another port: --live 127.0.0.1:PORT)"
            ),
            LiveError::Thread(e) => write!(
                f,
                "cannot start the live view: {e} (the system is out of threads; run without \
                 --live or stop other runs)"
            ),
        }
    }
}

impl std::error::Error for LiveError {}

/// What the live view saw; written to `plant.json` and `summary.json` (`live`).
#[derive(Debug, Default, Serialize)]
pub struct LiveStats {
    pub address: String,
    /// Viewers that connected with the protocol.
    pub clients: AtomicU64,
    /// Connections refused: no `foxglove.websocket.v1` subprotocol, a failed handshake or one
    /// not done within [`HANDSHAKE_TIMEOUT`], or beyond [`MAX_CONNECTIONS`].
    pub refused_connections: AtomicU64,
    /// Messages viewers sent that were not a subscribe or an unsubscribe: ignored.
    pub ignored_client_messages: AtomicU64,
    /// Steps the feed dropped because its queue was full or the queued steps were at
    /// [`MAX_QUEUED_BYTES`] (no viewer got them).
    pub dropped_steps: AtomicU64,
    /// Steps one viewer lost because its own queue was full (it read too slowly).
    pub client_dropped_steps: AtomicU64,
}

/// The live view's figures at one instant, as plant.json and summary.json hold them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LiveFigures {
    pub address: String,
    pub clients: u64,
    pub refused_connections: u64,
    pub ignored_client_messages: u64,
    pub dropped_steps: u64,
    pub client_dropped_steps: u64,
}

impl LiveStats {
    /// The figures now.
    pub fn figures(&self) -> LiveFigures {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LiveFigures {
            address: self.address.clone(),
            clients: g(&self.clients),
            refused_connections: g(&self.refused_connections),
            ignored_client_messages: g(&self.ignored_client_messages),
            dropped_steps: g(&self.dropped_steps),
            client_dropped_steps: g(&self.client_dropped_steps),
        }
    }
}

/// One step's messages, shared by every viewer; its bytes count against
/// [`MAX_QUEUED_BYTES`] until the last viewer's queue lets it go.
struct Batch {
    log_time: u64,
    messages: Vec<(u16, Vec<u8>)>,
    bytes: usize,
    queued: Arc<AtomicUsize>,
}

impl Drop for Batch {
    fn drop(&mut self) {
        self.queued.fetch_sub(self.bytes, Ordering::Relaxed);
    }
}

type Clients = Arc<Mutex<Vec<SyncSender<Arc<Batch>>>>>;

/// The recorder's end of the live view.
pub struct Feed {
    tx: Option<SyncSender<Arc<Batch>>>,
    stats: Arc<LiveStats>,
    /// Bytes of the steps queued for the viewers now.
    queued: Arc<AtomicUsize>,
}

impl Feed {
    /// Binds `addr` (loopback only) and serves `topics` to every viewer that connects.
    pub fn start(addr: SocketAddr, topics: &[Topic]) -> Result<Feed, LiveError> {
        if !addr.ip().is_loopback() {
            return Err(LiveError::NotLoopback(addr.to_string()));
        }
        let listener = TcpListener::bind(addr).map_err(|error| LiveError::Bind { addr, error })?;
        let stats = Arc::new(LiveStats {
            address: listener
                .local_addr()
                .map(|a| a.to_string())
                .unwrap_or_default(),
            ..LiveStats::default()
        });
        let advertise: Arc<str> = advertise(topics).into();
        let clients: Clients = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = sync_channel::<Arc<Batch>>(FEED_STEPS);
        let cpus = off_the_loop();
        {
            let clients = clients.clone();
            let stats = stats.clone();
            std::thread::Builder::new()
                .name("live-feed".into())
                .spawn(move || {
                    keep_off(cpus);
                    distribute(rx, clients, stats)
                })
                .map_err(LiveError::Thread)?;
        }
        {
            let stats = stats.clone();
            std::thread::Builder::new()
                .name("live-accept".into())
                .spawn(move || {
                    keep_off(cpus);
                    accept(listener, clients, advertise, stats, cpus)
                })
                .map_err(LiveError::Thread)?;
        }
        Ok(Feed {
            tx: Some(tx),
            stats,
            queued: Arc::new(AtomicUsize::new(0)),
        })
    }

    /// The address it serves on.
    pub fn address(&self) -> &str {
        &self.stats.address
    }

    /// Hands a step's messages on, never waiting: a full queue, or queued steps at
    /// [`MAX_QUEUED_BYTES`], drops the step (counted).
    pub fn send(&mut self, log_time: u64, messages: &[Message]) {
        let Some(tx) = self.tx.as_ref() else { return };
        let bytes = messages.iter().map(|m| m.data.len() + 64).sum::<usize>() + 64;
        if self.queued.load(Ordering::Relaxed) + bytes > MAX_QUEUED_BYTES {
            self.stats.dropped_steps.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.queued.fetch_add(bytes, Ordering::Relaxed);
        let batch = Arc::new(Batch {
            log_time,
            messages: messages
                .iter()
                .map(|m| (m.topic.id(), m.data.clone()))
                .collect(),
            bytes,
            queued: self.queued.clone(),
        });
        if let Err(TrySendError::Full(_)) = tx.try_send(batch) {
            self.stats.dropped_steps.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Ends the feed (viewers are told the stream ended) and returns its figures.
    pub fn finish(mut self) -> LiveFigures {
        self.tx = None;
        // Give the viewers' threads a moment to send what is queued and close.
        std::thread::sleep(Duration::from_millis(50));
        self.stats.figures()
    }

    /// Its figures so far.
    pub fn stats(&self) -> LiveFigures {
        self.stats.figures()
    }
}

/// The channels as the file has them: protobuf, each with the schema's `FileDescriptorSet` in
/// base64 (as the protocol carries a binary schema).
fn advertise(topics: &[Topic]) -> String {
    let schema = data_encoding::BASE64.encode(&super::schema::schema_data());
    let channels: Vec<Value> = topics
        .iter()
        .map(|t| {
            json!({
                "id": t.id(),
                "topic": t.name(),
                "encoding": "protobuf",
                "schemaName": t.schema_name(),
                "schema": schema,
                "schemaEncoding": "protobuf",
            })
        })
        .collect();
    json!({"op": "advertise", "channels": channels}).to_string()
}

fn distribute(rx: Receiver<Arc<Batch>>, clients: Clients, stats: Arc<LiveStats>) {
    for batch in rx {
        let mut list = clients.lock().unwrap_or_else(|p| p.into_inner());
        list.retain(|c| match c.try_send(batch.clone()) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                stats.client_dropped_steps.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        });
    }
    // The run ended: dropping the senders tells each viewer's thread.
    clients.lock().unwrap_or_else(|p| p.into_inner()).clear();
}

/// The CPUs the live view's threads run on: every CPU but those the thread that starts the
/// view may run on, when that leaves one (none: where the OS puts them). A thread takes its
/// creator's CPUs and scheduling, so after `sil run --rt` (the plant and its controller pinned
/// to one CPU under SCHED_FIFO 80) the viewers' threads would compete with the pair on its CPU
/// at its own priority; moved off it, they take nothing from the loop.
fn off_the_loop() -> Option<CpuSet> {
    let mine = rustix::thread::sched_getaffinity(None).ok()?;
    let mut others = CpuSet::new();
    for c in (0..CpuSet::MAX_CPU).filter(|&c| !mine.is_set(c)) {
        others.set(c);
    }
    // An empty intersection with the CPUs online (the plant may run on all) is refused.
    let online = std::fs::read_to_string("/sys/devices/system/cpu/online").ok()?;
    online
        .trim()
        .split(',')
        .filter_map(|r| {
            let (a, b) = r.split_once('-').unwrap_or((r, r));
            Some(a.parse::<usize>().ok()?..=b.parse::<usize>().ok()?)
        })
        .flatten()
        .any(|c| c < CpuSet::MAX_CPU && others.is_set(c))
        .then_some(others)
}

/// Moves the calling thread, one of the live view's, to `cpus` ([`off_the_loop`]); what the
/// OS refuses leaves it where it was.
fn keep_off(cpus: Option<CpuSet>) {
    if let Some(c) = cpus {
        let _ = rustix::thread::sched_setaffinity(None, &c);
    }
}

/// One of the [`MAX_CONNECTIONS`] connections, held by its thread while it lives.
struct Slot(Arc<AtomicUsize>);

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// What a connection beyond [`MAX_CONNECTIONS`] is told before it is closed.
fn busy_response() -> String {
    let body = format!(
        "the ttfs live view serves at most {MAX_CONNECTIONS} connections at once and all are \
         taken; connect again when a viewer leaves\n"
    );
    format!(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: {}\r\n\
         Retry-After: 1\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
}

/// Takes connections: each within [`MAX_CONNECTIONS`] gets a thread of its own, one beyond is
/// answered 503 and closed at once, without a thread and without waiting on it.
fn accept(
    listener: TcpListener,
    clients: Clients,
    advertise: Arc<str>,
    stats: Arc<LiveStats>,
    cpus: Option<CpuSet>,
) {
    let open = Arc::new(AtomicUsize::new(0));
    let busy = busy_response();
    loop {
        let stream = match listener.accept() {
            Ok((s, _)) => s,
            // Out of descriptors or a connection reset before it was taken: the server takes
            // no more for a moment, and takes again when they are back.
            Err(_) => {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
        };
        if open.fetch_add(1, Ordering::Relaxed) >= MAX_CONNECTIONS {
            open.fetch_sub(1, Ordering::Relaxed);
            stats.refused_connections.fetch_add(1, Ordering::Relaxed);
            if stream.set_nonblocking(true).is_ok() {
                let _ = (&stream).write(busy.as_bytes());
                // What it sent so far is read, so that the close is not a reset that loses
                // the answer.
                let _ = (&stream).read(&mut [0; 4096]);
                let _ = stream.shutdown(std::net::Shutdown::Write);
            }
            continue;
        }
        let slot = Slot(open.clone());
        let (ctx, crx) = sync_channel::<Arc<Batch>>(CLIENT_STEPS);
        let advertise = advertise.clone();
        let stats = stats.clone();
        clients.lock().unwrap_or_else(|p| p.into_inner()).push(ctx);
        let _ = std::thread::Builder::new()
            .name("live-client".into())
            .stack_size(CLIENT_STACK)
            .spawn(move || {
                keep_off(cpus);
                let _slot = slot;
                viewer::serve_client(stream, crx, &advertise, &stats)
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;
    use std::net::TcpStream;
    use tungstenite::{Message as WsMessage, WebSocket};

    /// When the run ends, a viewer gets the close frame with status 1000 (normal closure) and
    /// the reason, after the status that says so.
    #[test]
    fn the_live_view_closes_with_status_1000_and_a_reason() {
        let feed = Feed::start("127.0.0.1:0".parse().unwrap(), &[Topic::State]).unwrap();
        // serverInfo and advertise: the viewer is served.
        let mut ws = viewer(&feed);
        feed.finish();
        let mut status = None;
        let frame = loop {
            match ws.read().unwrap() {
                WsMessage::Text(t) => status = Some(t.to_string()),
                WsMessage::Close(f) => break f.expect("a close frame with a status"),
                _ => {}
            }
        };
        assert_eq!(u16::from(frame.code), 1000);
        assert_eq!(frame.reason.as_str(), RUN_ENDED);
        assert!(status.is_some_and(|s| s.contains(RUN_ENDED)));
    }

    /// A viewer of `feed`: the handshake done, serverInfo and advertise read.
    fn viewer(feed: &Feed) -> WebSocket<TcpStream> {
        let url = format!("ws://{}", feed.address());
        let stream = TcpStream::connect(feed.address()).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .unwrap();
        let mut req = tungstenite::client::IntoClientRequest::into_client_request(url).unwrap();
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
        );
        let (mut ws, _) = tungstenite::client::client(req, stream).unwrap();
        for _ in 0..2 {
            assert!(matches!(ws.read().unwrap(), WsMessage::Text(_)));
        }
        ws
    }

    /// Connections that never finish a handshake: those beyond the cap get a 503 at once,
    /// those within are closed when the handshake time is up, and a viewer that comes after
    /// the flood is served.
    #[test]
    fn a_flood_of_silent_connections_is_refused_and_the_server_recovers() {
        let feed = Feed::start("127.0.0.1:0".parse().unwrap(), &[Topic::State]).unwrap();
        let flood: Vec<TcpStream> = (0..MAX_CONNECTIONS + 40)
            .map(|_| {
                let s = TcpStream::connect(feed.address()).unwrap();
                // A watchdog, not a measure: the server closes them well before.
                s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
                s
            })
            .collect();
        let mut busy = 0;
        for mut s in flood {
            let mut got = Vec::new();
            // Until the server closes it: at once (503) or at the handshake's deadline.
            s.read_to_end(&mut got)
                .expect("the server closes a connection that never finishes its handshake");
            let text = String::from_utf8_lossy(&got);
            if text.starts_with("HTTP/1.1 503") {
                assert!(text.contains("at most 16 connections"), "{text}");
                busy += 1;
            } else {
                assert!(got.is_empty(), "{text}");
            }
        }
        assert!(busy >= 40, "{busy} connections got a 503");
        let mut ws = viewer(&feed);
        let stats = feed.finish();
        assert_eq!(stats.clients, 1);
        assert!(stats.refused_connections >= MAX_CONNECTIONS as u64 + 40);
        while !matches!(ws.read(), Ok(WsMessage::Close(_)) | Err(_)) {}
    }

    /// A message above the size limit closes that viewer with status 1009 before the server
    /// reads it; the server goes on serving.
    #[test]
    fn a_message_above_the_limit_closes_the_viewer_with_1009() {
        let feed = Feed::start("127.0.0.1:0".parse().unwrap(), &[Topic::State]).unwrap();
        let mut ws = viewer(&feed);
        let big = format!(
            r#"{{"op":"subscribe","subscriptions":[{}]}}"#,
            vec![r#"{"id":1,"channelId":1}"#; 4000].join(",")
        );
        assert!(big.len() > MAX_MESSAGE_BYTES);
        ws.send(WsMessage::text(big)).unwrap();
        let frame = loop {
            match ws.read() {
                Ok(WsMessage::Close(f)) => break f.expect("a close frame with a status"),
                Ok(_) => {}
                Err(e) => panic!("no close frame: {e}"),
            }
        };
        assert_eq!(u16::from(frame.code), 1009);
        assert!(frame.reason.contains("at most 65536 bytes"), "{frame}");
        let _ws = viewer(&feed);
        assert_eq!(feed.finish().clients, 2);
    }

    /// A viewer that reads nothing while big steps come: the steps queued for it never take
    /// more than the cap, and those beyond are dropped and counted.
    #[test]
    fn the_queued_steps_never_take_more_than_the_cap() {
        let mut feed = Feed::start("127.0.0.1:0".parse().unwrap(), &[Topic::State]).unwrap();
        let mut ws = viewer(&feed);
        let sub = json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 1}]});
        ws.send(WsMessage::text(sub.to_string())).unwrap();
        // The subscription holds once a message of the channel arrives.
        let step = |k: u64| Message {
            topic: Topic::State,
            log_time: k,
            data: vec![b' '; 64 << 10],
        };
        let mut k = 0;
        loop {
            feed.send(k, &[step(k)]);
            k += 1;
            if let Ok(WsMessage::Binary(b)) = ws.read() {
                if b[0] == 0x01 {
                    break;
                }
            }
        }
        // Now it reads nothing: its socket fills, then its queue, then the cap.
        for k in k..k + 2 * CLIENT_STEPS as u64 {
            feed.send(k, &[step(k)]);
            assert!(feed.queued.load(Ordering::Relaxed) <= MAX_QUEUED_BYTES);
        }
        assert!(feed.stats().dropped_steps > 0, "{:?}", feed.stats());
        drop(ws);
        feed.finish();
    }

    /// Started by a thread pinned to one CPU (as `sil run --rt` pins the plant), the live
    /// view's threads run on the other CPUs only.
    #[test]
    fn the_live_view_threads_keep_off_the_cpu_the_loop_is_pinned_to() {
        let mine = rustix::thread::sched_getaffinity(None).unwrap();
        let cpus: Vec<usize> = (0..CpuSet::MAX_CPU).filter(|&c| mine.is_set(c)).collect();
        if cpus.len() < 2 {
            eprintln!("one CPU only: nothing to keep off");
            return;
        }
        let pinned = cpus[cpus.len() - 1];
        let mut feed = std::thread::spawn(move || {
            let mut one = CpuSet::new();
            one.set(pinned);
            rustix::thread::sched_setaffinity(None, &one).unwrap();
            Feed::start("127.0.0.1:0".parse().unwrap(), &[Topic::State]).unwrap()
        })
        .join()
        .unwrap();
        let mut ws = viewer(&feed);
        // A step's time frame: the feed's thread and this viewer's have run.
        let step = Message {
            topic: Topic::State,
            log_time: 5,
            data: vec![1],
        };
        feed.send(5, &[step]);
        while !matches!(ws.read().unwrap(), WsMessage::Binary(_)) {}
        let mut seen = 0;
        for t in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
            let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
            if !comm.starts_with("live-") {
                continue;
            }
            // Another test's live view, started by an unpinned thread, may run anywhere.
            let status = std::fs::read_to_string(t.path().join("status")).unwrap_or_default();
            let Some(list) = status
                .lines()
                .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            else {
                continue;
            };
            let set: Vec<usize> = list
                .trim()
                .split(',')
                .flat_map(|r| {
                    let (a, b) = r.split_once('-').unwrap_or((r, r));
                    a.parse().unwrap_or(0)..=b.parse().unwrap_or(0)
                })
                .collect();
            if !set.contains(&pinned) {
                seen += 1;
            }
        }
        // Its feed, its accept and its viewer's threads at least.
        assert!(seen >= 3, "{seen} live threads off CPU {pinned}");
        drop(ws);
        feed.finish();
    }

    #[test]
    fn the_live_address_must_be_loopback() {
        assert!(parse_addr("127.0.0.1:8765").is_ok());
        assert!(parse_addr("[::1]:9000").is_ok());
        let e = parse_addr("0.0.0.0:8765").unwrap_err();
        assert!(e.contains("loopback address only"), "{e}");
        let e = parse_addr("localhost").unwrap_err();
        assert!(e.contains("is not an address"), "{e}");
    }
}
