//! One viewer of the live view: its handshake, the steps it is sent, what it sends and how it is
//! closed, on a thread of its own.
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message as WsMessage, WebSocket};

use super::subscriptions::Subscriptions;
use super::{Batch, LiveStats, HANDSHAKE_TIMEOUT, MAX_MESSAGE_BYTES, SUBPROTOCOL};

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

pub(super) fn serve_client(
    stream: TcpStream,
    rx: Receiver<Arc<Batch>>,
    advertise: &str,
    stats: &LiveStats,
) {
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
