//! One viewer's WebSocket session: the `hello` with the scene, then
//! frames as they are published, and steering commands the other way.
//!
//! A session is one thread that both reads and writes, on a socket with a
//! short timeout, so a quiet viewer costs a wake-up per tick. A frame is
//! written only when the previous one has left the socket: a slow link
//! gets fewer frames, always the newest, and never a backlog. A link that
//! is behind (a newer frame came while one was still leaving) gets the
//! next [`DECIMATED_FRAMES`] frames decimated to the server's budget, so
//! that it sees the run move at all; then it is tried on full frames again.
//!
//! A page reads the socket faster than it draws, so its link is never
//! behind by that test. The page therefore says `drawn` after it has drawn
//! a frame, and from a viewer that has said it once the session sends the
//! next frame only after the last was drawn; a draw that took longer than
//! [`SLOW_DRAW`] (the page below 10 frames a second) makes the next
//! [`DECIMATED_FRAMES`] frames decimated, as a link behind does.

use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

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
/// Frames sent decimated once a link is found behind.
pub const DECIMATED_FRAMES: u32 = 8;
/// A page that takes longer than this to draw a frame is behind.
pub const SLOW_DRAW: Duration = Duration::from_millis(100);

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
pub fn serve(stream: TcpStream, shared: Arc<Shared>, id: u64) {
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
        id,
        seen: 0,
        flushed: true,
        decimate: 0,
        acks: false,
        sent: None,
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
    /// The session's number, which inspection answers are addressed to.
    id: u64,
    /// The `seq` of the last frame written.
    seen: u64,
    /// Whether everything written has left for the socket.
    flushed: bool,
    /// Frames still to send decimated.
    decimate: u32,
    /// The viewer says when it has drawn a frame.
    acks: bool,
    /// The last frame's step and when it was sent, until the viewer says
    /// it was drawn.
    sent: Option<(u64, Instant)>,
}

impl Session {
    fn run(&mut self, ws: &mut WebSocket<TcpStream>) {
        while !self.shared.stop.load(Ordering::Relaxed) {
            let reply = match ws.read() {
                Ok(Message::Text(t)) => self.text(t.as_str()),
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
            let answer = self.shared.inspector.reply_for(self.id).map(Message::text);
            for r in reply.into_iter().chain(answer) {
                if !self.write(ws, r) {
                    return;
                }
            }
            if !self.send_frame(ws) || !self.flush(ws) {
                return;
            }
        }
    }

    /// Writes the newest frame if the last has left; false if the
    /// connection is gone.
    fn send_frame(&mut self, ws: &mut WebSocket<TcpStream>) -> bool {
        let Some(p) = self.shared.slot.newer_than(self.seen) else {
            return true;
        };
        if !self.flushed {
            // A newer frame while the last is still leaving: behind.
            self.decimate = DECIMATED_FRAMES;
            return true;
        }
        if self.acks && self.sent.is_some() {
            // The last is not drawn yet.
            return true;
        }
        self.seen = p.seq;
        let bytes = if self.decimate > 0 {
            self.decimate -= 1;
            p.decimated(self.shared.slow_frame_bytes)
        } else {
            p.bytes()
        };
        // The draw is timed from here: the encoding is the server's time.
        self.sent = Some((p.step(), Instant::now()));
        self.write(ws, Message::Binary(bytes))
    }

    /// A text message: `drawn` (no answer), or [`Session::command`].
    fn text(&mut self, text: &str) -> Option<Message> {
        let parsed = Command::parse(text, &self.shared.commands);
        if let Ok(Command::Drawn { step }) = parsed {
            self.acks = true;
            // A late word for an earlier frame releases nothing.
            if let Some((_, at)) = self.sent.filter(|&(s, _)| s == step) {
                self.sent = None;
                if at.elapsed() > SLOW_DRAW {
                    self.decimate = DECIMATED_FRAMES;
                }
            }
            return None;
        }
        Some(self.command(parsed))
    }

    /// A command queued for the run (acknowledged), or the reason it was
    /// refused. An inspection goes to the inspector; its answer is the
    /// acknowledgement.
    fn command(&self, parsed: Result<Command, CommandError>) -> Message {
        let parsed = parsed.and_then(|c| match c {
            Command::Inspect { id } => {
                self.shared.inspector.ask(self.id, id);
                Ok(c)
            }
            _ => self.shared.steering.push(c.clone()).map(|()| c),
        });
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
