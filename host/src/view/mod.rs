//! The live view: a small HTTP and WebSocket server that streams a run's
//! frames to a browser page and takes steering commands back.
//!
//! The module owns the server ([`ViewServer`]), the frame and its binary
//! encoding ([`frame`]), the scene description sent at connect
//! ([`scene`]), the steering commands and their queue ([`command`]), the
//! page (`assets/index.html`, `assets/view.js`, embedded in the binary),
//! and the replay of a finished run ([`replay::serve_replay`]).
//!
//! # How a run loop uses it
//!
//! ```no_run
//! # use blaze_host::view::{ViewServer, ViewOptions, scene::ViewScene, frame::Frame};
//! # fn f(model: &blaze_host::engine::model::Model, frame: Frame) -> Result<(), blaze_host::view::ViewError> {
//! let addr = "127.0.0.1:8080".parse().expect("an address");
//! let server = ViewServer::start(addr, ViewScene::from_model(model), &ViewOptions::default())?;
//! eprintln!("view: {}", server.url());
//! eprintln!("from another machine: {}", server.ssh_line());
//! // between steps:
//! for command in server.drain_commands() { /* apply, log */ }
//! if server.wants_frame() {
//!     server.publish(frame); // never blocks on a viewer
//! }
//! # Ok(()) }
//! ```
//!
//! [`ViewServer::publish`] swaps the newest frame into a slot
//! ([`slot::FrameSlot`]); each viewer's thread takes the newest when its
//! socket has room, so the simulation never waits for a viewer, and a
//! frame is encoded once, by the first viewer that sends it.
//! [`ViewServer::wants_frame`] says whether a frame is worth building now
//! (a viewer is connected and the frame interval has passed), so a run
//! without viewers reads nothing back from the device.
//!
//! A viewer whose link is behind (a frame still leaving its socket when
//! the next is published), or a page that draws slowly (it says when it
//! has drawn a frame, and gets the next only then), is sent decimated
//! frames, every k-th particle within [`ViewOptions::slow_frame_bytes`],
//! for a while, rather than a backlog ([`client`]).
//!
//! Commands arrive validated ([`command::Command`]); the run applies them
//! between steps in order. An `inspect` goes to [`inspect::Inspector`]
//! instead: the run answers it between steps with the particle's exact
//! state ([`ViewServer::take_inspections`], [`ViewServer::answer`]). A malformed, oversize, unknown or out-of-range
//! message is answered with an error to its client alone and is not queued.
//!
//! # Security
//!
//! The server listens on loopback unless [`ViewOptions::allow_remote`] is
//! set; then it makes a random token (the OS RNG) that the page and the
//! stream require in their URL ([`ViewServer::url`] carries it). It serves
//! its two embedded assets and the stream, nothing else (404, 403, 405).
//! For a remote GPU machine the better way is a loopback server and an
//! ssh tunnel ([`ViewServer::ssh_line`]).

pub mod client;
pub mod command;
pub mod frame;
pub mod http;
pub mod inspect;
pub mod live;
pub mod pool;
pub mod replay;
pub mod scene;
pub mod slot;

#[cfg(test)]
mod browser_tests;
#[cfg(test)]
mod tests;

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use command::{Command, CommandContext, Steering};
use frame::Frame;
use http::{Policy, Route};
use scene::ViewScene;
use slot::FrameSlot;

/// Why the view could not start or replay.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("{0} is not a loopback address: listening beyond this machine needs the explicit remote option (and then a token)")]
    RemoteNotAllowed(SocketAddr),
    #[error("cannot draw a token from the OS random source: {0}")]
    Random(String),
    #[error("cannot start the server thread: {0}")]
    Thread(std::io::Error),
    #[error(transparent)]
    Run(#[from] crate::Error),
}

/// How the server runs.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    /// Allow a non-loopback address; the server then requires a token.
    pub allow_remote: bool,
    /// The shortest time between frames [`ViewServer::wants_frame`] asks for.
    pub frame_interval: Duration,
    /// Most viewers at once; more are refused with 503.
    pub max_clients: usize,
    /// The size a frame is decimated to for a viewer whose link is behind.
    pub slow_frame_bytes: usize,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            allow_remote: false,
            frame_interval: Duration::from_millis(50),
            max_clients: 8,
            slow_frame_bytes: 512 << 10,
        }
    }
}

/// Most connections handled at once (page loads and streams together);
/// past it new ones are dropped, so a flood cannot spawn threads unbounded.
const MAX_CONNECTIONS: usize = 64;
/// How long an idle accept loop sleeps before it looks again.
const ACCEPT_POLL: Duration = Duration::from_millis(20);
/// How long a client may take to send its request head.
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);

/// What the accept loop and the sessions share with the server handle.
#[derive(Debug)]
pub struct Shared {
    pub slot: FrameSlot,
    pub steering: Steering,
    pub commands: CommandContext,
    /// The `hello` message, made once.
    pub hello: String,
    pub inspector: inspect::Inspector,
    pub slow_frame_bytes: usize,
    pub stop: AtomicBool,
    /// Numbers the sessions, for the answers meant for one of them.
    next_session: AtomicU64,
    clients: AtomicUsize,
    connections: AtomicUsize,
    max_clients: usize,
    policy: Policy,
}

/// A running view server; dropping it stops the server.
#[derive(Debug)]
pub struct ViewServer {
    shared: Arc<Shared>,
    addr: SocketAddr,
    frame_interval: Duration,
    last_publish: Mutex<Option<Instant>>,
    accept: Option<JoinHandle<()>>,
}

fn random_token() -> Result<String, ViewError> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| ViewError::Random(e.to_string()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

impl ViewServer {
    /// Listens on `addr` (port 0: any free port) and serves `scene`'s view.
    pub fn start(
        addr: SocketAddr,
        scene: ViewScene,
        opts: &ViewOptions,
    ) -> Result<Self, ViewError> {
        let remote = !addr.ip().is_loopback();
        if remote && !opts.allow_remote {
            return Err(ViewError::RemoteNotAllowed(addr));
        }
        let token = if remote { Some(random_token()?) } else { None };
        let bind = |source| ViewError::Bind { addr, source };
        let listener = TcpListener::bind(addr).map_err(bind)?;
        listener.set_nonblocking(true).map_err(bind)?;
        let addr = listener.local_addr().map_err(bind)?;
        let shared = Arc::new(Shared {
            slot: FrameSlot::default(),
            steering: Steering::default(),
            commands: scene.command_context(),
            hello: scene.hello(),
            inspector: inspect::Inspector::default(),
            slow_frame_bytes: opts.slow_frame_bytes,
            stop: AtomicBool::new(false),
            next_session: AtomicU64::new(1),
            clients: AtomicUsize::new(0),
            connections: AtomicUsize::new(0),
            max_clients: opts.max_clients,
            policy: Policy { token },
        });
        let s = Arc::clone(&shared);
        let accept = std::thread::Builder::new()
            .name("blaze-view".into())
            .spawn(move || accept_loop(listener, s))
            .map_err(ViewError::Thread)?;
        Ok(ViewServer {
            shared,
            addr,
            frame_interval: opts.frame_interval,
            last_publish: Mutex::new(None),
            accept: Some(accept),
        })
    }

    /// The address the server listens on (with the port it got).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The token a non-loopback server requires.
    pub fn token(&self) -> Option<&str> {
        self.shared.policy.token.as_deref()
    }

    /// The page's address, with the token where one is needed. A server on
    /// an unspecified address (0.0.0.0) is named by 127.0.0.1 here; from
    /// another machine, use this machine's name instead.
    pub fn url(&self) -> String {
        let ip = if self.addr.ip().is_unspecified() {
            "127.0.0.1".to_string()
        } else {
            match self.addr {
                SocketAddr::V4(a) => a.ip().to_string(),
                SocketAddr::V6(a) => format!("[{}]", a.ip()),
            }
        };
        let query = self
            .token()
            .map(|t| format!("?token={t}"))
            .unwrap_or_default();
        format!("http://{ip}:{}/{query}", self.addr.port())
    }

    /// The command that forwards the view from a remote machine to the
    /// local one (run it locally, then open the URL there).
    pub fn ssh_line(&self) -> String {
        let port = self.addr.port();
        let user = std::env::var("USER").unwrap_or_else(|_| "USER".into());
        let host = std::fs::read_to_string("/etc/hostname")
            .ok()
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "THIS_HOST".into());
        format!("ssh -N -L {port}:127.0.0.1:{port} {user}@{host}   # then open http://127.0.0.1:{port}/")
    }

    /// Viewers connected now.
    pub fn clients(&self) -> usize {
        self.shared.clients.load(Ordering::Relaxed)
    }

    /// Whether a frame is worth building: a viewer is connected and the
    /// frame interval has passed since the last publication.
    pub fn wants_frame(&self) -> bool {
        let last = *self.last_publish.lock().unwrap_or_else(|e| e.into_inner());
        self.clients() > 0 && last.is_none_or(|t| t.elapsed() >= self.frame_interval)
    }

    /// Makes `frame` the newest; never waits for a viewer.
    pub fn publish(&self, frame: Frame) {
        self.shared.slot.publish(Arc::new(frame));
        *self.last_publish.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
    }

    /// The commands viewers sent since the last call, oldest first.
    pub fn drain_commands(&self) -> Vec<Command> {
        self.shared.steering.drain()
    }

    /// The particles viewers asked about, each with the asking session.
    pub fn take_inspections(&self) -> Vec<(u64, u32)> {
        self.shared.inspector.take_requests()
    }

    /// Sends `reply` (an [`inspect::particle_json`]) to session `session`.
    pub fn answer(&self, session: u64, reply: String) {
        self.shared.inspector.answer(session, reply);
    }

    /// Answers every inspection from `rows` at `step` (a replay, which has
    /// no run to ask).
    pub fn serve_rows(&self, step: u64, rows: Vec<crate::backend::ParticleRow>) {
        self.shared.inspector.fix(step, rows);
    }

    /// Stops accepting and ends every session (they see the flag within a
    /// tick); also what dropping the server does.
    pub fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

impl Drop for ViewServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                if shared.connections.load(Ordering::Relaxed) >= MAX_CONNECTIONS {
                    continue;
                }
                shared.connections.fetch_add(1, Ordering::Relaxed);
                let s = Arc::clone(&shared);
                let spawned = std::thread::Builder::new()
                    .name("blaze-view-conn".into())
                    .spawn(move || {
                        connection(stream, &s);
                        s.connections.fetch_sub(1, Ordering::Relaxed);
                    });
                if spawned.is_err() {
                    shared.connections.fetch_sub(1, Ordering::Relaxed);
                }
            }
            Err(_) => std::thread::sleep(ACCEPT_POLL),
        }
    }
}

/// One connection: a page asset, a refusal, or a stream session.
fn connection(mut stream: TcpStream, shared: &Arc<Shared>) {
    // The listener is non-blocking; its accepted sockets must not be.
    if stream.set_nonblocking(false).is_err()
        || stream.set_read_timeout(Some(HEAD_TIMEOUT)).is_err()
    {
        return;
    }
    let Some(head) = http::read_head(&mut stream) else {
        return;
    };
    match http::route(&head, &shared.policy) {
        Route::Stream { accept_key } => {
            let n = shared.clients.fetch_add(1, Ordering::Relaxed);
            if n >= shared.max_clients {
                let busy = Route::Refuse {
                    status: 503,
                    reason: "Service Unavailable",
                };
                let _ = http::respond(&mut stream, &busy);
            } else if http::switch_protocols(&mut stream, &accept_key).is_ok() {
                let id = shared.next_session.fetch_add(1, Ordering::Relaxed);
                client::serve(stream, Arc::clone(shared), id);
                shared.inspector.forget(id);
            }
            shared.clients.fetch_sub(1, Ordering::Relaxed);
        }
        other => {
            let _ = http::respond(&mut stream, &other);
        }
    }
}
