//! One viewer's WebSocket session: the `hello` with the scene, then
//! frames as they are published, and steering commands the other way.
//!
//! A session is one thread that both reads and writes, on a socket with a
//! short timeout, so a quiet viewer costs a wake-up per tick. A frame is
//! written only when the previous one has left the socket: a slow link
//! gets fewer frames, always the newest, and never a backlog.

use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use tungstenite::protocol::{Role, WebSocketConfig};
use tungstenite::{Error as WsError, Message, WebSocket};

use crate::view::command::{Command, CommandError};
use crate::view::Shared;

/// How long a read or write waits before the session looks at the slot
/// and the stop flag again.
const TICK: Duration = Duration::from_millis(10);
/// Largest message tungstenite assembles. Commands are refused past
/// [`crate::view::command::MAX_MESSAGE_BYTES`] with an error, and the
/// session goes on; only past this larger bound is the connection closed.
const MAX_WS_MESSAGE: usize = 64 << 10;

fn json_reply(kind: &str, key: &str, text: &str) -> Message {
    Message::text(serde_json::json!({"type": kind, key: text}).to_string())
}

fn is_timeout(e: &WsError) -> bool {
    matches!(e, WsError::Io(io) if matches!(
        io.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    ))
}

/// Runs a session on a stream whose handshake is done, until the viewer
/// leaves, the connection fails, or the server stops.
pub fn serve(stream: TcpStream, shared: Arc<Shared>) {
    if stream.set_read_timeout(Some(TICK)).is_err() || stream.set_write_timeout(Some(TICK)).is_err()
    {
        return;
    }
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_WS_MESSAGE))
        .max_frame_size(Some(MAX_WS_MESSAGE));
    let mut ws = WebSocket::from_raw_socket(stream, Role::Server, Some(config));
    let mut session = Session {
        shared,
        seen: 0,
        flushed: true,
    };
    if ws
        .write(Message::text(session.shared.hello.clone()))
        .is_ok()
    {
        session.run(&mut ws);
    }
    let _ = ws.close(None);
    let _ = ws.flush();
}

struct Session {
    shared: Arc<Shared>,
    /// The `seq` of the last frame written.
    seen: u64,
    /// Whether everything written has left for the socket.
    flushed: bool,
}

impl Session {
    fn run(&mut self, ws: &mut WebSocket<TcpStream>) {
        while !self.shared.stop.load(Ordering::Relaxed) {
            let reply = match ws.read() {
                Ok(Message::Text(t)) => Some(self.command(t.as_str())),
                Ok(Message::Binary(_)) => Some(json_reply(
                    "error",
                    "message",
                    &CommandError::Binary.to_string(),
                )),
                Ok(_) => None,
                Err(e) if is_timeout(&e) => None,
                Err(WsError::Capacity(e)) => {
                    let _ = ws.write(json_reply("error", "message", &e.to_string()));
                    return;
                }
                Err(_) => return,
            };
            if let Some(r) = reply {
                if !self.write(ws, r) {
                    return;
                }
            }
            if self.flushed {
                if let Some(p) = self.shared.slot.newer_than(self.seen) {
                    self.seen = p.seq;
                    if !self.write(ws, Message::Binary(p.bytes())) {
                        return;
                    }
                }
            }
            if !self.flush(ws) {
                return;
            }
        }
    }

    /// A text message: a command queued for the run (acknowledged), or
    /// the reason it was refused.
    fn command(&self, text: &str) -> Message {
        let parsed = Command::parse(text, &self.shared.commands)
            .and_then(|c| self.shared.steering.push(c.clone()).map(|()| c));
        match parsed {
            Ok(c) => Message::text(format!(r#"{{"type":"ack","command":{}}}"#, c.to_json())),
            Err(e) => json_reply("error", "message", &e.to_string()),
        }
    }

    /// Queues a message; false if the connection is gone.
    fn write(&mut self, ws: &mut WebSocket<TcpStream>, m: Message) -> bool {
        self.flushed = false;
        match ws.write(m) {
            Ok(()) => true,
            Err(e) => is_timeout(&e),
        }
    }

    /// Pushes what is queued; false if the connection is gone.
    fn flush(&mut self, ws: &mut WebSocket<TcpStream>) -> bool {
        match ws.flush() {
            Ok(()) => {
                self.flushed = true;
                true
            }
            Err(e) => is_timeout(&e),
        }
    }
}
