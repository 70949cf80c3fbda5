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
//! The crates.io `foxglove` SDK serves this protocol too, but brings tokio, prost and the C
//! builds of zstd and lz4 (61 crates this workspace does not have); this server is one file
//! over `tungstenite`'s blocking sockets.
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::{Message as WsMessage, WebSocket};

use super::{Message, Topic};

/// The subprotocol a viewer must ask for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The address `--live` serves on when given none.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Steps the feed queue holds before it drops (about 40 s of a 100 Hz run).
const FEED_STEPS: usize = 4096;
/// Steps a viewer's queue holds before that viewer loses steps.
const CLIENT_STEPS: usize = 4096;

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
    /// Connections refused (no `foxglove.websocket.v1` subprotocol, a failed handshake).
    pub refused_connections: AtomicU64,
    /// Messages viewers sent that were not a subscribe or an unsubscribe: ignored.
    pub ignored_client_messages: AtomicU64,
    /// Steps the feed dropped because its queue was full (no viewer got them).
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

/// One step's messages, shared by every viewer.
struct Batch {
    log_time: u64,
    messages: Vec<(u16, Vec<u8>)>,
}

type Clients = Arc<Mutex<Vec<SyncSender<Arc<Batch>>>>>;

/// The recorder's end of the live view.
pub struct Feed {
    tx: Option<SyncSender<Arc<Batch>>>,
    stats: Arc<LiveStats>,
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
        let advertise = advertise(topics);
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
                .spawn(move || {
                    for stream in listener.incoming().flatten() {
                        let (ctx, crx) = sync_channel::<Arc<Batch>>(CLIENT_STEPS);
                        let advertise = advertise.clone();
                        let stats = stats.clone();
                        clients.lock().unwrap_or_else(|p| p.into_inner()).push(ctx);
                        let _ = std::thread::Builder::new()
                            .name("live-client".into())
                            .spawn(move || serve_client(stream, crx, &advertise, &stats));
                    }
                })
                .map_err(LiveError::Thread)?;
        }
        Ok(Feed {
            tx: Some(tx),
            stats,
        })
    }

    /// The address it serves on.
    pub fn address(&self) -> &str {
        &self.stats.address
    }

    /// Hands a step's messages on, never waiting: a full queue drops the step (counted).
    pub fn send(&mut self, log_time: u64, messages: &[Message]) {
        let Some(tx) = self.tx.as_ref() else { return };
        let batch = Arc::new(Batch {
            log_time,
            messages: messages
                .iter()
                .map(|m| (m.topic.id(), m.data.clone()))
                .collect(),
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

fn advertise(topics: &[Topic]) -> String {
    let channels: Vec<Value> = topics
        .iter()
        .map(|t| {
            json!({
                "id": t.id(),
                "topic": t.name(),
                "encoding": "json",
                "schemaName": t.schema_name(),
                "schema": t.schema().to_string(),
                "schemaEncoding": "jsonschema",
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
    let mut ws = match tungstenite::accept_hdr(stream, handshake) {
        Ok(ws) => ws,
        Err(_) => {
            stats.refused_connections.fetch_add(1, Ordering::Relaxed);
            return;
        }
    };
    stats.clients.fetch_add(1, Ordering::Relaxed);
    let _ = ws
        .get_ref()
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
    // channel id -> subscription id
    let mut subs: Vec<(u16, u32)> = Vec::new();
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
            close(&mut ws);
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
            Err(_) => return,
        }
    }
}

/// What the live view tells its viewers when the run ends: in a status and as the reason of
/// the close frame (status 1000, a normal closure).
pub const RUN_ENDED: &str = "the run ended";

/// Closes with status 1000 and [`RUN_ENDED`], then reads until the viewer answers the close
/// (a few hundred reads of the 2 ms timeout at most: a viewer that never answers is left).
fn close(ws: &mut WebSocket<TcpStream>) {
    let frame = tungstenite::protocol::CloseFrame {
        code: tungstenite::protocol::frame::coding::CloseCode::Normal,
        reason: RUN_ENDED.into(),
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

fn send_batch(
    ws: &mut WebSocket<TcpStream>,
    b: &Batch,
    subs: &[(u16, u32)],
) -> tungstenite::Result<()> {
    let mut time = Vec::with_capacity(9);
    time.push(0x02);
    time.extend_from_slice(&b.log_time.to_le_bytes());
    ws.write(WsMessage::binary(time))?;
    for (channel, data) in &b.messages {
        for &(_, sub) in subs.iter().filter(|(c, _)| c == channel) {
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

fn status(ws: &mut WebSocket<TcpStream>, level: u8, message: &str) {
    let _ = ws.send(WsMessage::text(
        json!({"op": "status", "level": level, "message": message}).to_string(),
    ));
}

fn ignored(ws: &mut WebSocket<TcpStream>, what: &str, stats: &LiveStats) {
    stats
        .ignored_client_messages
        .fetch_add(1, Ordering::Relaxed);
    status(
        ws,
        1,
        &format!("the ttfs live view is read-only: {what} was ignored"),
    );
}

fn handle_text(
    ws: &mut WebSocket<TcpStream>,
    text: &str,
    subs: &mut Vec<(u16, u32)>,
    stats: &LiveStats,
) {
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
            for s in list {
                let id = s.get("id").and_then(Value::as_u64);
                let ch = s.get("channelId").and_then(Value::as_u64);
                match (id, ch) {
                    (Some(id), Some(ch)) if super::CHANNELS.iter().any(|t| t.id() as u64 == ch) => {
                        subs.retain(|&(_, s)| s as u64 != id);
                        subs.push((ch as u16, id as u32));
                    }
                    _ => status(
                        ws,
                        2,
                        &format!("subscribe: no such channel or a malformed entry: {s}"),
                    ),
                }
            }
        }
        Some("unsubscribe") => {
            let ids: Vec<u64> = v
                .get("subscriptionIds")
                .and_then(Value::as_array)
                .map(|a| a.iter().filter_map(Value::as_u64).collect())
                .unwrap_or_default();
            subs.retain(|&(_, s)| !ids.contains(&(s as u64)));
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
        // serverInfo and advertise: the viewer is served.
        for _ in 0..2 {
            assert!(matches!(ws.read().unwrap(), WsMessage::Text(_)));
        }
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
