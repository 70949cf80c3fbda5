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
//! The crates.io `foxglove` SDK serves this protocol too, but brings tokio, prost and the C
//! builds of zstd and lz4 (61 crates this workspace does not have); this server is one file
//! over `tungstenite`'s blocking sockets.
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message as WsMessage, WebSocket};

use super::{Message, Topic};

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
        {
            let clients = clients.clone();
            let stats = stats.clone();
            std::thread::Builder::new()
                .name("live-feed".into())
                .spawn(move || distribute(rx, clients, stats))
                .map_err(LiveError::Thread)?;
        }
        {
            let stats = stats.clone();
            std::thread::Builder::new()
                .name("live-accept".into())
                .spawn(move || accept(listener, clients, advertise, stats))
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
fn accept(listener: TcpListener, clients: Clients, advertise: Arc<str>, stats: Arc<LiveStats>) {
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
                let _slot = slot;
                serve_client(stream, crx, &advertise, &stats)
            });
    }
}

/// A socket whose reads end at a deadline (the handshake's), or after the socket's own read
/// timeout once the deadline is lifted.
struct Deadline {
    stream: TcpStream,
    until: Option<Instant>,
}

impl Read for Deadline {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if let Some(until) = self.until {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(std::io::ErrorKind::TimedOut.into());
            }
            self.stream.set_read_timeout(Some(left))?;
        }
        self.stream.read(buf)
    }
}

impl Write for Deadline {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.stream.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.stream.flush()
    }
}

type Socket = WebSocket<Deadline>;

/// The limits of one viewer's socket: messages and frames up to [`MAX_MESSAGE_BYTES`], small
/// buffers, and a write buffer that cannot grow past 1 MiB.
fn ws_config() -> WebSocketConfig {
    WebSocketConfig::default()
        .read_buffer_size(16 << 10)
        .write_buffer_size(64 << 10)
        .max_write_buffer_size(1 << 20)
        .max_message_size(Some(MAX_MESSAGE_BYTES))
        .max_frame_size(Some(MAX_MESSAGE_BYTES))
}

/// The handshake: only viewers that speak `foxglove.websocket.v1`.
#[allow(clippy::result_large_err)]
fn handshake(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut e = ErrorResponse::new(Some(format!(
            "this is a Foxglove WebSocket server: connect with the subprotocol {SUBPROTOCOL}\n"
        )));
        *e.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
        return Err(e);
    }
    resp.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
    );
    Ok(resp)
}

fn serve_client(stream: TcpStream, rx: Receiver<Arc<Batch>>, advertise: &str, stats: &LiveStats) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_write_timeout(Some(Duration::from_secs(2)));
    let socket = Deadline {
        stream,
        until: Some(Instant::now() + HANDSHAKE_TIMEOUT),
    };
    let mut ws = match tungstenite::accept_hdr_with_config(socket, handshake, Some(ws_config())) {
        Ok(ws) => ws,
        Err(_) => {
            stats.refused_connections.fetch_add(1, Ordering::Relaxed);
            return;
        }
    };
    stats.clients.fetch_add(1, Ordering::Relaxed);
    ws.get_mut().until = None;
    let _ = ws
        .get_ref()
        .stream
        .set_read_timeout(Some(Duration::from_millis(2)));
    let info = json!({
        "op": "serverInfo",
        "name": "ttfs plant (read-only)",
        "capabilities": ["time"],
        "supportedEncodings": [],
        "metadata": {"read_only": "true"},
        "sessionId": format!("{}", std::process::id()),
    });
    if ws.send(WsMessage::text(info.to_string())).is_err()
        || ws.send(WsMessage::text(advertise.to_string())).is_err()
    {
        return;
    }
    let mut subs = Subscriptions::default();
    loop {
        // Send what is queued.
        let mut ended = false;
        let mut first = true;
        loop {
            let got = if first {
                first = false;
                rx.recv_timeout(Duration::from_millis(5))
            } else {
                rx.try_recv().map_err(|e| match e {
                    std::sync::mpsc::TryRecvError::Empty => RecvTimeoutError::Timeout,
                    std::sync::mpsc::TryRecvError::Disconnected => RecvTimeoutError::Disconnected,
                })
            };
            match got {
                Ok(b) => {
                    if send_batch(&mut ws, &b, &subs).is_err() {
                        return;
                    }
                }
                Err(RecvTimeoutError::Timeout) => break,
                Err(RecvTimeoutError::Disconnected) => {
                    ended = true;
                    break;
                }
            }
        }
        if ws.flush().is_err() {
            return;
        }
        if ended {
            let _ = ws.send(WsMessage::text(
                json!({"op": "status", "level": 0, "message": RUN_ENDED, "id": "ended"})
                    .to_string(),
            ));
            close(&mut ws, CloseCode::Normal, RUN_ENDED);
            return;
        }
        // Read what the viewer sent.
        match ws.read() {
            Ok(WsMessage::Text(t)) => handle_text(&mut ws, t.as_str(), &mut subs, stats),
            Ok(WsMessage::Binary(_)) => ignored(&mut ws, "a binary message", stats),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(tungstenite::Error::Capacity(_)) => {
                stats
                    .ignored_client_messages
                    .fetch_add(1, Ordering::Relaxed);
                // A close reason fits in 123 bytes.
                let why = format!(
                    "the ttfs live view takes messages of at most {MAX_MESSAGE_BYTES} bytes"
                );
                close(&mut ws, CloseCode::Size, &why);
                return;
            }
            Err(_) => return,
        }
    }
}

/// What the live view tells its viewers when the run ends: in a status and as the reason of
/// the close frame (status 1000, a normal closure).
pub const RUN_ENDED: &str = "the run ended";

/// Closes with status `code` and `reason`, then reads until the viewer answers the close
/// (a few hundred reads of the 2 ms timeout at most: a viewer that never answers is left).
fn close(ws: &mut Socket, code: CloseCode, reason: &str) {
    let frame = tungstenite::protocol::CloseFrame {
        code,
        reason: reason.into(),
    };
    if ws.close(Some(frame)).is_err() {
        return;
    }
    for _ in 0..250 {
        match ws.read() {
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                let _ = ws.flush();
            }
            Err(_) => return,
        }
    }
}

fn send_batch(ws: &mut Socket, b: &Batch, subs: &Subscriptions) -> tungstenite::Result<()> {
    let mut time = Vec::with_capacity(9);
    time.push(0x02);
    time.extend_from_slice(&b.log_time.to_le_bytes());
    ws.write(WsMessage::binary(time))?;
    for (channel, data) in &b.messages {
        for sub in subs.of(*channel) {
            let mut m = Vec::with_capacity(13 + data.len());
            m.push(0x01);
            m.extend_from_slice(&sub.to_le_bytes());
            m.extend_from_slice(&b.log_time.to_le_bytes());
            m.extend_from_slice(data);
            ws.write(WsMessage::binary(m))?;
        }
    }
    Ok(())
}

fn status(ws: &mut Socket, level: u8, message: &str) {
    let _ = ws.send(WsMessage::text(
        json!({"op": "status", "level": level, "message": message}).to_string(),
    ));
}

fn ignored(ws: &mut Socket, what: &str, stats: &LiveStats) {
    stats
        .ignored_client_messages
        .fetch_add(1, Ordering::Relaxed);
    status(
        ws,
        1,
        &format!("the ttfs live view is read-only: {what} was ignored"),
    );
}

/// A viewer's subscriptions: subscription id -> channel id, at most [`MAX_SUBSCRIPTIONS`].
#[derive(Debug, Default)]
struct Subscriptions {
    by_id: BTreeMap<u32, u16>,
}

/// What one subscribe message did.
#[derive(Debug, Default, PartialEq, Eq)]
struct Subscribed {
    added: usize,
    /// Entries that name no channel of the log or are not {id, channelId}, and the first.
    malformed: usize,
    first_malformed: Option<String>,
    /// Entries refused because the viewer holds [`MAX_SUBSCRIPTIONS`].
    over_limit: usize,
}

impl Subscriptions {
    /// Adds the entries of a subscribe's `subscriptions` (an id already held moves to the
    /// entry's channel).
    fn subscribe(&mut self, list: &[Value]) -> Subscribed {
        let mut r = Subscribed::default();
        for s in list {
            let id = s
                .get("id")
                .and_then(Value::as_u64)
                .and_then(|i| u32::try_from(i).ok());
            let ch = s.get("channelId").and_then(Value::as_u64);
            match (id, ch) {
                (Some(id), Some(ch)) if super::CHANNELS.iter().any(|t| t.id() as u64 == ch) => {
                    if self.by_id.len() >= MAX_SUBSCRIPTIONS && !self.by_id.contains_key(&id) {
                        r.over_limit += 1;
                    } else {
                        self.by_id.insert(id, ch as u16);
                        r.added += 1;
                    }
                }
                _ => {
                    r.malformed += 1;
                    if r.first_malformed.is_none() {
                        let mut text = s.to_string();
                        if text.len() > 200 {
                            let mut cut = 200;
                            while !text.is_char_boundary(cut) {
                                cut -= 1;
                            }
                            text.truncate(cut);
                            text.push_str("...");
                        }
                        r.first_malformed = Some(text);
                    }
                }
            }
        }
        r
    }

    fn unsubscribe(&mut self, ids: &[Value]) {
        for id in ids.iter().filter_map(Value::as_u64) {
            if let Ok(id) = u32::try_from(id) {
                self.by_id.remove(&id);
            }
        }
    }

    /// The subscription ids on `channel`.
    fn of(&self, channel: u16) -> impl Iterator<Item = u32> + '_ {
        self.by_id
            .iter()
            .filter(move |(_, &c)| c == channel)
            .map(|(&s, _)| s)
    }
}

impl Subscribed {
    /// The one status a subscribe gets when some of it was refused.
    fn complaint(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.malformed > 0 {
            parts.push(format!(
                "{} entries name no channel of the log or are not {{\"id\", \"channelId\"}} \
                 (the first: {})",
                self.malformed,
                self.first_malformed.as_deref().unwrap_or("")
            ));
        }
        if self.over_limit > 0 {
            parts.push(format!(
                "{} entries were refused: a viewer holds at most {MAX_SUBSCRIPTIONS} \
                 subscriptions (unsubscribe some first)",
                self.over_limit
            ));
        }
        (!parts.is_empty()).then(|| format!("subscribe: {}", parts.join("; ")))
    }
}

fn handle_text(ws: &mut Socket, text: &str, subs: &mut Subscriptions, stats: &LiveStats) {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(_) => return ignored(ws, "a message that is not JSON", stats),
    };
    match v.get("op").and_then(Value::as_str) {
        Some("subscribe") => {
            let list = v.get("subscriptions").and_then(Value::as_array);
            let Some(list) = list else {
                return ignored(ws, "a subscribe without subscriptions", stats);
            };
            if let Some(why) = subs.subscribe(list).complaint() {
                status(ws, 2, &why);
            }
        }
        Some("unsubscribe") => {
            let ids = v.get("subscriptionIds").and_then(Value::as_array);
            subs.unsubscribe(ids.map_or(&[][..], Vec::as_slice));
        }
        Some(op) => ignored(ws, &format!("op {op:?}"), stats),
        None => ignored(ws, "a message without an op", stats),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// A subscribe beyond the cap adds nothing past it and says so once, however many
    /// entries it has; ids are kept by id, so re-subscribing an id moves it, and unsubscribe
    /// removes exactly the ids named.
    #[test]
    fn subscriptions_are_capped_and_a_subscribe_gets_one_complaint() {
        let mut subs = Subscriptions::default();
        let ch = Topic::State.id() as u64;
        let list: Vec<Value> = (0..5000)
            .map(|i| json!({"id": i, "channelId": ch}))
            .chain([json!({"id": 9, "channelId": 999}), json!("junk")])
            .collect();
        let r = subs.subscribe(&list);
        assert_eq!(r.added, MAX_SUBSCRIPTIONS);
        assert_eq!(r.over_limit, 5000 - MAX_SUBSCRIPTIONS);
        assert_eq!(r.malformed, 2);
        let why = r.complaint().unwrap();
        assert!(why.contains("at most 64 subscriptions"), "{why}");
        assert!(
            why.contains(r#"the first: {"channelId":999,"id":9}"#),
            "{why}"
        );
        assert_eq!(subs.of(Topic::State.id()).count(), MAX_SUBSCRIPTIONS);
        // An id held moves to another channel even at the cap.
        let r = subs.subscribe(&[json!({"id": 3, "channelId": Topic::Command.id()})]);
        assert_eq!((r.added, r.complaint()), (1, None));
        assert_eq!(subs.of(Topic::Command.id()).collect::<Vec<_>>(), [3]);
        subs.unsubscribe(&[json!(3), json!(4), json!(1u64 << 40)]);
        assert_eq!(subs.of(Topic::Command.id()).count(), 0);
        assert_eq!(subs.of(Topic::State.id()).count(), MAX_SUBSCRIPTIONS - 2);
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
