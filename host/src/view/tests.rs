//! The server over real loopback sockets: what it serves and refuses, the
//! stream, steering replies, several clients, the token, the replay, a
//! slow reader's decimated frames.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use tungstenite::{Message, WebSocket};

use super::command::{Command, MAX_MESSAGE_BYTES};
use super::frame::{decode, DecodedFrame, Frame, FrameParticle};
use super::scene::{ViewMesh, ViewScene, ViewType};
use super::{ViewError, ViewOptions, ViewServer};

const WAIT: Duration = Duration::from_secs(5);

fn scene() -> ViewScene {
    ViewScene {
        name: "test".into(),
        domain: ([0.0; 3], [1.0; 3]),
        types: vec![ViewType {
            name: "bead".into(),
            radius: 0.01,
            shape: 0,
        }],
        meshes: vec![ViewMesh {
            name: "gate".into(),
            gate: true,
            triangles: vec![0.0; 9],
        }],
        ..ViewScene::default()
    }
}

fn frame(step: u64) -> Frame {
    Frame {
        step,
        time: step as f64 * 1e-4,
        rate: 1e6,
        kinetic_energy: 0.5,
        discharge: None,
        gravity: [0.0, 0.0, -9.81],
        paused: false,
        domain: ([0.0; 3], [1.0; 3]),
        particles: vec![FrameParticle {
            pos: [0.25, 0.5, 0.75],
            quat: [1.0, 0.0, 0.0, 0.0],
            ptype: 0,
            speed: 1.0,
        }],
        packed: None,
    }
}

fn local() -> ViewServer {
    let addr: SocketAddr = "127.0.0.1:0".parse().unwrap();
    ViewServer::start(addr, scene(), &ViewOptions::default()).unwrap()
}

fn loopback(server: &ViewServer) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], server.local_addr().port()))
}

/// One GET; the status code and the body.
fn get(addr: SocketAddr, target: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(WAIT)).unwrap();
    write!(s, "GET {target} HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

fn connect(addr: SocketAddr, query: &str) -> Result<WebSocket<TcpStream>, String> {
    let stream = TcpStream::connect(addr).unwrap();
    stream.set_read_timeout(Some(WAIT)).unwrap();
    let url = format!("ws://{addr}/stream{query}");
    tungstenite::client(url, stream)
        .map(|(ws, _)| ws)
        .map_err(|e| e.to_string())
}

/// Connects and reads the `hello`.
fn viewer(addr: SocketAddr) -> WebSocket<TcpStream> {
    let mut ws = connect(addr, "").unwrap();
    let hello = text(&mut ws);
    assert!(hello.contains(r#""type":"hello""#), "{hello}");
    ws
}

fn text(ws: &mut WebSocket<TcpStream>) -> String {
    loop {
        match ws.read().unwrap() {
            Message::Text(t) => return t.to_string(),
            Message::Binary(_) => continue,
            _ => continue,
        }
    }
}

fn next_frame(ws: &mut WebSocket<TcpStream>) -> DecodedFrame {
    loop {
        if let Message::Binary(b) = ws.read().unwrap() {
            return decode(&b).unwrap();
        }
    }
}

fn eventually(what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < WAIT, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn view_serves_its_two_assets_and_nothing_else() {
    let server = local();
    let addr = loopback(&server);
    let (status, page) = get(addr, "/");
    assert_eq!(status, 200);
    assert!(page.contains("<script src=\"view.js\">"));
    let (status, js) = get(addr, "/view.js");
    assert_eq!(status, 200);
    assert!(js.contains("function decodeFrame"));
    for path in [
        "/etc/passwd",
        "/favicon.ico",
        "/../Cargo.toml",
        "/view.js/x",
    ] {
        assert_eq!(get(addr, path).0, 404, "{path}");
    }
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(WAIT)).unwrap();
    write!(
        s,
        "POST / HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 0\r\n\r\n"
    )
    .unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    assert!(reply.starts_with("HTTP/1.1 405"), "{reply}");
}

#[test]
fn view_streams_the_newest_frame_only() {
    let server = local();
    // Published before anyone looks: only the last is ever sent.
    for step in 1..=3 {
        server.publish(frame(step));
    }
    let mut ws = viewer(loopback(&server));
    let f = next_frame(&mut ws);
    assert_eq!(f.step, 3);
    assert!((f.positions[0][2] - 0.75).abs() < 1e-4);
    eventually("a viewer counted", || {
        server.clients() == 1 && server.wants_frame()
    });
    server.publish(frame(4));
    assert_eq!(next_frame(&mut ws).step, 4);
    assert!(!server.wants_frame(), "the frame interval has not passed");
}

#[test]
fn view_refuses_bad_messages_and_keeps_the_connection() {
    let server = local();
    let mut ws = viewer(loopback(&server));
    let oversize = format!(
        r#"{{"type":"pause","pad":"{}"}}"#,
        "x".repeat(MAX_MESSAGE_BYTES)
    );
    let bad = [
        "{not json".to_string(),
        oversize,
        r#"{"type":"self_destruct"}"#.to_string(),
        r#"{"type":"step","steps":0}"#.to_string(),
        r#"{"type":"gravity","g":[0,0,-1e6]}"#.to_string(),
        r#"{"type":"open_gate","gate":"nope"}"#.to_string(),
    ];
    for m in &bad {
        ws.send(Message::text(m.clone())).unwrap();
        let reply = text(&mut ws);
        assert!(reply.contains(r#""type":"error""#), "{m:.40} -> {reply}");
    }
    ws.send(Message::binary(vec![1u8, 2, 3])).unwrap();
    assert!(text(&mut ws).contains(r#""type":"error""#));
    assert!(
        server.drain_commands().is_empty(),
        "a refused message was queued"
    );
    // Still up: a good command is acknowledged and queued.
    ws.send(Message::text(r#"{"type":"gravity","g":[1,0,-9.81]}"#))
        .unwrap();
    assert!(text(&mut ws).contains(r#""type":"ack""#));
    ws.send(Message::text(r#"{"type":"open_gate"}"#)).unwrap();
    assert!(text(&mut ws).contains(r#""type":"ack""#));
    assert_eq!(
        server.drain_commands(),
        vec![
            Command::Gravity([1.0, 0.0, -9.81]),
            Command::OpenGate { gate: None }
        ]
    );
    server.publish(frame(9));
    assert_eq!(next_frame(&mut ws).step, 9);
}

#[test]
fn view_survives_a_second_client_and_a_disconnect() {
    let server = local();
    let addr = loopback(&server);
    let mut a = viewer(addr);
    let mut b = viewer(addr);
    server.publish(frame(1));
    assert_eq!(next_frame(&mut a).step, 1);
    assert_eq!(next_frame(&mut b).step, 1);
    // A leaves without a close handshake, mid-stream.
    drop(a);
    for step in 2..=20 {
        server.publish(frame(step));
    }
    eventually("the gone client counted out", || server.clients() == 1);
    let mut last = 0;
    while last < 20 {
        last = next_frame(&mut b).step;
    }
    b.send(Message::text(r#"{"type":"pause"}"#)).unwrap();
    assert!(text(&mut b).contains("ack"));
    assert_eq!(server.drain_commands(), vec![Command::Pause]);
    // And a new client after that gets the newest frame.
    let mut c = viewer(addr);
    assert_eq!(next_frame(&mut c).step, 20);
}

#[test]
fn view_beyond_loopback_needs_the_option_and_the_token() {
    let any: SocketAddr = "0.0.0.0:0".parse().unwrap();
    let refused = ViewServer::start(any, scene(), &ViewOptions::default());
    assert!(matches!(refused, Err(ViewError::RemoteNotAllowed(_))));
    let opts = ViewOptions {
        allow_remote: true,
        ..ViewOptions::default()
    };
    let server = ViewServer::start(any, scene(), &opts).unwrap();
    let token = server.token().unwrap().to_string();
    assert_eq!(token.len(), 32);
    assert!(server.url().ends_with(&format!("/?token={token}")));
    let addr = loopback(&server);
    assert_eq!(get(addr, "/").0, 403);
    assert_eq!(get(addr, "/?token=0000").0, 403);
    assert!(connect(addr, "").is_err());
    assert!(connect(addr, "?token=wrong").is_err());
    assert_eq!(get(addr, &format!("/?token={token}")).0, 200);
    let mut ws = connect(addr, &format!("?token={token}")).unwrap();
    assert!(text(&mut ws).contains("hello"));
    server.publish(frame(5));
    assert_eq!(next_frame(&mut ws).step, 5);
    // Two servers, two tokens.
    let other = ViewServer::start(any, scene(), &opts).unwrap();
    assert_ne!(other.token(), server.token());
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("blaze-view-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Two beads and a prism in a box: a run to replay.
fn replay_scene() -> String {
    use crate::scene::builder::{Contact, ParticleType, Particles, SceneBuilder, Shape, Wall};
    SceneBuilder::new()
        .name("replay-test")
        .dt_auto()
        .duration(0.01)
        .stats_interval(100)
        .material("m")
        .contact("m", "m", Contact::linear(1.0e4).restitution(0.5))
        .sphere_type("bead", 0.005, 2500.0, "m")
        .particle_type(ParticleType::new(
            "prism",
            Shape::Builtin("hexagonal_prism".into(), 0.006),
            2700.0,
            "m",
        ))
        .wall(Wall::boxed([0.0; 3], [0.1; 3], "m").named("bin"))
        .particles(
            Particles::list("bead")
                .at([0.02, 0.02, 0.02])
                .at([0.05, 0.05, 0.02]),
        )
        .particles(Particles::list("prism").at([0.08, 0.08, 0.05]))
        .to_toml()
}

#[test]
fn view_replay_shows_final_csv() {
    use crate::backend::ParticleRow;
    use crate::io::output::{particle_line, PARTICLE_HEADER};
    let dir = temp_dir("replay");
    std::fs::write(dir.join("scene.toml"), replay_scene()).unwrap();
    let h = 0.5f64.sqrt();
    let rows = [
        (
            [0.021, 0.019, 0.0049],
            [0.0, 0.0, -0.3],
            [1.0, 0.0, 0.0, 0.0],
            0,
        ),
        (
            [0.05, 0.051, 0.0051],
            [0.1, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            0,
        ),
        ([0.079, 0.08, 0.006], [0.0, 0.0, 0.0], [h, 0.0, 0.0, h], 1),
    ];
    let mut csv = format!("{PARTICLE_HEADER}\n");
    for (id, (pos, vel, quat, ptype)) in rows.iter().enumerate() {
        let r = ParticleRow {
            id: id as u32,
            ptype: *ptype,
            pos: *pos,
            vel: *vel,
            quat: *quat,
            angvel: [0.0; 3],
        };
        csv.push_str(&particle_line(&r));
        csv.push('\n');
    }
    std::fs::write(dir.join("final.csv"), csv).unwrap();
    std::fs::write(
        dir.join("stats.csv"),
        "step,time_s,ke_trans_J,ke_rot_J\n0,0,0,0\n400,4.0e-3,2.5e-4,5.0e-5\n",
    )
    .unwrap();

    let addr: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let server = super::replay::serve_replay(&dir, addr, &ViewOptions::default()).unwrap();
    let mut ws = connect(loopback(&server), "").unwrap();
    let hello = text(&mut ws);
    assert!(
        hello.contains(r#""name":"prism""#) && hello.contains(r#""faces""#),
        "{hello:.300}"
    );
    let f = next_frame(&mut ws);
    assert_eq!((f.step, f.time), (400, 4.0e-3));
    assert!((f.kinetic_energy - 3.0e-4).abs() < 1e-12);
    assert!(f.paused);
    let (lo, hi) = f.domain;
    for (i, (pos, vel, quat, ptype)) in rows.iter().enumerate() {
        assert_eq!(f.types[i], *ptype as u16);
        for a in 0..3 {
            let tol = f64::from(hi[a] - lo[a]) / 65535.0;
            assert!(
                (f64::from(f.positions[i][a]) - pos[a]).abs() <= tol,
                "particle {i} axis {a}"
            );
        }
        let speed = (vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2]).sqrt();
        assert!((f64::from(f.speeds[i]) - speed).abs() < 1e-4);
        let dot: f64 = (0..4).map(|c| quat[c] * f64::from(f.quats[i][c])).sum();
        assert!(dot.abs() > 0.999);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A live run steered over the stream: it starts paused, a step command
/// advances it by exactly that many steps, gravity and a snapshot are
/// applied and logged, a pause during the run stops the step counter, and
/// a resume lets the run finish.
#[test]
fn live_view_steers_a_running_scene() {
    use crate::engine::run::{run_model_observed, RunOptions};
    use crate::engine::sim::{Device, Precision};
    use crate::scene::{LoadOptions, Scene};
    let dir = temp_dir("live");
    let text = replay_scene().replace("duration = 0.01", "duration = 0.5");
    let Scene { model, output } = Scene::parse(&text, "live", &LoadOptions::default()).unwrap();
    let server = ViewServer::start(
        "127.0.0.1:0".parse().unwrap(),
        ViewScene::from_model(&model),
        &ViewOptions::default(),
    )
    .unwrap();
    let addr = loopback(&server);
    let mut live = super::live::LiveView::new(server, model.gravity, model.domain).paused();
    let steps = model.steps;
    let opts = RunOptions {
        out_dir: dir.join("o"),
        device: Device::Cpu,
        precision: Precision::F32,
        resume: None,
        wall_limit: None,
    };
    let run = std::thread::spawn(move || {
        run_model_observed(&model, &output, &opts, &mut |_| {}, &mut live).map(|s| s.last_step)
    });
    let mut ws = viewer(addr);
    let send = |ws: &mut WebSocket<TcpStream>, m: &str| ws.send(Message::text(m)).unwrap();
    let first = next_frame(&mut ws);
    assert!(
        first.paused && first.step == 0,
        "{:?}",
        (first.paused, first.step)
    );
    send(&mut ws, r#"{"type":"gravity","g":[0.0,1.0,-9.81]}"#);
    send(&mut ws, r#"{"type":"save_snapshot"}"#);
    send(&mut ws, r#"{"type":"step","steps":7}"#);
    eventually("seven steps", || {
        let f = next_frame(&mut ws);
        f.paused && f.step == 7 && f.gravity == [0.0f32, 1.0, -9.81]
    });
    send(&mut ws, r#"{"type":"resume"}"#);
    eventually("the run under way", || !next_frame(&mut ws).paused);
    send(&mut ws, r#"{"type":"pause"}"#);
    let mut at = 0;
    eventually("a paused frame", || {
        let f = next_frame(&mut ws);
        at = f.step;
        f.paused
    });
    assert!(at > 7 && at < steps, "paused at {at} of {steps}");
    for _ in 0..3 {
        assert_eq!(next_frame(&mut ws).step, at, "a paused run stepped");
    }
    send(&mut ws, r#"{"type":"resume"}"#);
    drop(ws);
    assert_eq!(run.join().unwrap().unwrap(), steps);
    let log = std::fs::read_to_string(dir.join("o/steering.log")).unwrap();
    let lines: Vec<&str> = log.lines().collect();
    assert_eq!(lines.len(), 6, "{log}");
    assert!(
        lines[0].starts_with("0 ") && lines[0].contains("gravity"),
        "{log}"
    );
    assert!(
        lines[3].starts_with("7 ") && lines[3].contains("resume"),
        "{log}"
    );
    assert!(lines[4].starts_with(&format!("{at} ")), "{log}");
    assert!(dir.join("o/snapshot_00000000.csv").is_file());
}

/// A frame of `n` particles, particle `id` at x = id / n.
fn wide_frame(step: u64, n: usize) -> Frame {
    let mut f = frame(step);
    f.particles = (0..n)
        .map(|id| FrameParticle {
            pos: [id as f64 / n as f64, 0.5, 0.5],
            ..f.particles[0]
        })
        .collect();
    f
}

/// A loopback server that decimates to `budget` bytes.
fn budget_server(budget: usize) -> ViewServer {
    let opts = ViewOptions {
        slow_frame_bytes: budget,
        ..ViewOptions::default()
    };
    ViewServer::start("127.0.0.1:0".parse().unwrap(), scene(), &opts).unwrap()
}

/// A reader that stops reading while a frame far larger than the socket's
/// buffers is on its way: the publisher goes on regardless (every frame
/// published while nothing is read), and once the reader reads again it
/// gets the newest frame decimated within the budget, every k-th particle,
/// for [`super::client::DECIMATED_FRAMES`] frames, then full frames again.
#[test]
fn view_sends_a_slow_reader_decimated_frames_and_the_run_never_waits() {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;
    const N: usize = 1_000_000;
    let budget = 64 << 10;
    let server = Arc::new(budget_server(budget));
    let mut ws = viewer(loopback(&server));
    eventually("a viewer counted", || server.clients() == 1);
    let big = wide_frame(1, N);
    let published = Arc::new(AtomicU64::new(0));
    let (s, p, f) = (Arc::clone(&server), Arc::clone(&published), big.clone());
    // The run: publishes 20 frames, the session taking the first before
    // the others come, while this thread reads nothing.
    let run = std::thread::spawn(move || {
        for step in 1..=20u64 {
            s.publish(Frame { step, ..f.clone() });
            p.store(step, Ordering::Relaxed);
            let pause = if step == 1 { 300 } else { 10 };
            std::thread::sleep(Duration::from_millis(pause));
        }
    });
    eventually("the run's 20 frames, unread", || {
        published.load(Ordering::Relaxed) == 20
    });
    run.join().unwrap();
    let first = next_frame(&mut ws);
    assert_eq!((first.step, first.stride, first.types.len()), (1, 1, N));
    let stride = big.stride_for(budget);
    assert!(stride > 1);
    let mut received = Vec::new();
    for k in 0..super::client::DECIMATED_FRAMES as u64 {
        let bytes = loop {
            if let Message::Binary(b) = ws.read().unwrap() {
                break b;
            }
        };
        assert!(bytes.len() <= budget, "{} bytes", bytes.len());
        let d = decode(&bytes).unwrap();
        assert_eq!(d.stride as usize, stride);
        for (i, p) in d.positions.iter().enumerate().step_by(97) {
            let x = (i * stride) as f32 / N as f32;
            assert!(
                (p[0] - x).abs() < 2e-5,
                "particle {i}: x {} is not id {}'s",
                p[0],
                i * stride
            );
        }
        received.push(d.step);
        server.publish(wide_frame(21 + k, N));
    }
    assert_eq!(received[0], 20, "the newest frame, not a backlog");
    let again = next_frame(&mut ws);
    assert_eq!(
        (again.stride, again.types.len()),
        (1, N),
        "full frames again"
    );
}

/// Reads the next frame, or `None` if none comes within `wait`.
fn frame_within(ws: &mut WebSocket<TcpStream>, wait: Duration) -> Option<DecodedFrame> {
    ws.get_mut().set_read_timeout(Some(wait)).unwrap();
    let got = loop {
        match ws.read() {
            Ok(Message::Binary(b)) => break Some(decode(&b).unwrap()),
            Ok(_) => continue,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                break None
            }
            Err(e) => panic!("{e}"),
        }
    };
    ws.get_mut().set_read_timeout(Some(WAIT)).unwrap();
    got
}

/// A page that says `drawn`: once it has said it, no frame comes until
/// the last is drawn, however many the run publishes; a draw slower than
/// [`super::client::SLOW_DRAW`] brings the newest frame decimated, for
/// [`super::client::DECIMATED_FRAMES`] frames, then full frames again.
/// A reader that never says it gets frames as they come (the tests above).
#[test]
fn a_page_gets_the_next_frame_once_it_has_drawn_the_last() {
    use super::client::{DECIMATED_FRAMES, SLOW_DRAW};
    const N: usize = 20_000;
    let budget = 64 << 10;
    let server = budget_server(budget);
    let mut ws = viewer(loopback(&server));
    let drawn = |ws: &mut WebSocket<TcpStream>, step: u64| {
        ws.send(Message::text(format!(
            r#"{{"type":"drawn","step":{step}}}"#
        )))
        .unwrap();
    };
    server.publish(wide_frame(1, N));
    assert_eq!(next_frame(&mut ws).stride, 1);
    drawn(&mut ws, 1);
    server.publish(wide_frame(2, N));
    let second = next_frame(&mut ws);
    assert_eq!(
        (second.step, second.stride),
        (2, 1),
        "a quick draw: full frames"
    );
    // Not drawn yet: frames 3 and 4 are published, none is sent.
    server.publish(wide_frame(3, N));
    server.publish(wide_frame(4, N));
    assert!(
        frame_within(&mut ws, 3 * SLOW_DRAW).is_none(),
        "a frame came before the last was drawn"
    );
    // A word for an earlier frame releases nothing.
    drawn(&mut ws, 1);
    assert!(
        frame_within(&mut ws, SLOW_DRAW).is_none(),
        "a stale drawn released a frame"
    );
    drawn(&mut ws, 2);
    let late = next_frame(&mut ws);
    assert_eq!(late.step, 4, "the newest frame, not a backlog");
    assert!(late.stride > 1, "a slow draw: decimated");
    let mut last = late.step;
    for k in 1..DECIMATED_FRAMES as u64 {
        drawn(&mut ws, last);
        last = 4 + k;
        server.publish(wide_frame(last, N));
        assert!(
            next_frame(&mut ws).stride > 1,
            "frame {k} after the slow draw"
        );
    }
    drawn(&mut ws, last);
    server.publish(wide_frame(100, N));
    let again = next_frame(&mut ws);
    assert_eq!((again.step, again.stride), (100, 1), "full frames again");
}
