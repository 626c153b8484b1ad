//! The page in a real browser: headless Chromium, driven through the
//! DevTools protocol over its WebSocket, against a live run: particles and
//! walls drawn where the page's camera puts them, the controls steering
//! the run (pause, step, tilt, the gate), a clicked particle's exact state,
//! bad messages from the page's own socket, a public server's token.
//! `.ci/run` installs Chromium and runs these (`--ignored`); elsewhere
//! they need `chromium` on the PATH.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use glam::{DMat4, DVec3, DVec4};
use serde_json::{json, Value};
use tungstenite::{Message, WebSocket};

use super::live::LiveView;
use super::scene::ViewScene;
use super::{ViewOptions, ViewServer};
use crate::engine::run::{run_model_observed, RunOptions};
use crate::engine::sim::{Device, Precision};
use crate::io::output::read_particles;
use crate::scene::builder::{Contact, Discharge, Particles, SceneBuilder, Wall};
use crate::scene::{LoadOptions, Scene};

const WAIT: Duration = Duration::from_secs(20);
const SIZE: (u32, u32) = (800, 600);
/// The page's palette for types 0 and 1 (view.js), and its background.
const ORANGE: [f64; 3] = [0.90, 0.55, 0.20];
const BLUE: [f64; 3] = [0.30, 0.60, 0.90];
const BACKGROUND: [f64; 3] = [0.08, 0.09, 0.11];
/// The page's palette entry 3, the fourth initial layer's colour.
const LAYER_3: [f64; 3] = [0.85, 0.35, 0.45];
/// The page's plane and box walls (view.js `WALL_RGBA`), and the colour
/// one face over the background makes.
const WALL: [f64; 4] = [0.35, 0.55, 0.75, 0.35];

fn wall_over_background() -> [f64; 3] {
    [0, 1, 2].map(|c| WALL[3] * WALL[c] + (1.0 - WALL[3]) * BACKGROUND[c])
}

struct Browser {
    child: Child,
    ws: WebSocket<TcpStream>,
    next_id: u64,
    session: String,
    _profile: tempdir::Dir,
}

mod tempdir {
    /// A scratch directory removed on drop.
    pub struct Dir(pub std::path::PathBuf);
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl Browser {
    /// Chromium with a blank page, and a DevTools session attached to a
    /// new tab at `url`.
    fn open(url: &str) -> Browser {
        // One profile each: Chromium locks its profile, and tests run
        // side by side.
        static OPENED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let k = OPENED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let profile =
            std::env::temp_dir().join(format!("blaze-chromium-{}-{k}", std::process::id()));
        let mut child = Process::new("chromium")
            .args([
                "--headless=new",
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--remote-debugging-port=0",
                "--hide-scrollbars",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg(format!("--window-size={},{}", SIZE.0, SIZE.1))
            .arg("about:blank")
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .expect("chromium on the PATH (.ci/run installs it)");
        let stderr = child.stderr.take().expect("stderr");
        let endpoint = BufReader::new(stderr)
            .lines()
            .map_while(|l| l.ok())
            .find_map(|l| {
                l.split_once("DevTools listening on ")
                    .map(|(_, u)| u.trim().to_string())
            })
            .expect("chromium's DevTools address");
        let addr = endpoint
            .trim_start_matches("ws://")
            .split('/')
            .next()
            .expect("host:port")
            .to_string();
        let stream = TcpStream::connect(&addr).expect("DevTools port");
        stream.set_read_timeout(Some(WAIT)).expect("timeout");
        let (ws, _) = tungstenite::client(endpoint.as_str(), stream).expect("DevTools socket");
        let mut b = Browser {
            child,
            ws,
            next_id: 0,
            session: String::new(),
            _profile: tempdir::Dir(profile),
        };
        let target = b.call("Target.createTarget", json!({ "url": "about:blank" }));
        let id = target["targetId"].as_str().expect("target").to_string();
        let attached = b.call(
            "Target.attachToTarget",
            json!({ "targetId": id, "flatten": true }),
        );
        b.session = attached["sessionId"].as_str().expect("session").to_string();
        // The viewport itself, whatever the window's frame takes.
        let (w, h) = SIZE;
        let metrics = json!({ "width": w, "height": h, "deviceScaleFactor": 1, "mobile": false });
        b.call("Emulation.setDeviceMetricsOverride", metrics);
        b.navigate(url);
        b
    }

    fn navigate(&mut self, url: &str) {
        self.call("Page.navigate", json!({ "url": url }));
    }

    /// A click of the left button at a viewport pixel, as a user makes it.
    fn click_at(&mut self, (x, y): (f64, f64)) {
        for kind in ["mousePressed", "mouseReleased"] {
            let e = json!({ "type": kind, "x": x, "y": y, "button": "left", "clickCount": 1 });
            self.call("Input.dispatchMouseEvent", e);
        }
    }

    /// One DevTools command (in the tab's session once attached) and its
    /// result.
    fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if !self.session.is_empty() {
            msg["sessionId"] = json!(self.session);
        }
        self.ws.send(Message::text(msg.to_string())).expect("send");
        loop {
            let Message::Text(t) = self.ws.read().expect("DevTools reply") else {
                continue;
            };
            let v: Value = serde_json::from_str(&t).expect("JSON");
            if v["id"].as_u64() == Some(id) {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
    }

    /// A JavaScript expression's value in the page.
    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({ "expression": expr, "returnByValue": true }),
        );
        r["result"]["value"].clone()
    }

    /// A promise's value in the page, once it settles.
    fn eval_await(&mut self, expr: &str) -> Value {
        let params = json!({ "expression": expr, "returnByValue": true, "awaitPromise": true });
        self.call("Runtime.evaluate", params)["result"]["value"].clone()
    }

    /// Whether the viewport pixel shows the canvas (no panel over it).
    fn canvas_at(&mut self, (x, y): (f64, f64)) -> bool {
        let e = format!("document.elementFromPoint({x}, {y})?.id === 'gl'");
        self.eval(&e) == json!(true)
    }

    /// Waits until the page has drawn a frame.
    fn until_drawn(&mut self) {
        until(self, "a frame drawn", |b| {
            b.eval("window.blazeView && blazeView.framesReceived > 0 && !blazeView.dirty")
                == json!(true)
        });
    }

    /// The tab as RGB rows.
    fn screenshot(&mut self) -> (u32, u32, Vec<u8>) {
        let r = self.call("Page.captureScreenshot", json!({ "format": "png" }));
        let png = base64(r["data"].as_str().expect("image data"));
        let mut d = png::Decoder::new(std::io::Cursor::new(png));
        d.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = d.read_info().expect("png");
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).expect("frame");
        let channels = info.color_type.samples();
        let rgb = buf[..info.buffer_size()]
            .chunks(channels)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        (info.width, info.height, rgb)
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn base64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let digits: Vec<u8> = s.bytes().filter(|&c| c != b'=').map(val).collect();
    digits
        .chunks(4)
        .flat_map(|q| {
            let n = q.iter().fold(0u32, |a, &d| a << 6 | d as u32) << (6 * (4 - q.len()));
            let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
            bytes.into_iter().take(q.len() * 3 / 4)
        })
        .collect()
}

/// The page's camera (view.js `camera()`), as a matrix to pixels.
fn projection(cam: &Value, w: f64, h: f64) -> impl Fn(DVec3) -> (f64, f64) {
    let f = |k: &str| cam[k].as_f64().expect("camera");
    let t = &cam["target"];
    let target = DVec3::new(
        t[0].as_f64().expect("target"),
        t[1].as_f64().expect("target"),
        t[2].as_f64().expect("target"),
    );
    let (yaw, pitch, dist) = (f("yaw"), f("pitch"), f("dist"));
    let eye = target
        + dist
            * DVec3::new(
                pitch.cos() * yaw.cos(),
                pitch.cos() * yaw.sin(),
                pitch.sin(),
            );
    let view = DMat4::look_at_rh(eye, target, DVec3::Z);
    let proj = DMat4::perspective_rh_gl(0.8, w / h, dist * 0.01, dist * 10.0);
    let m = proj * view;
    move |p| {
        let c = m * DVec4::new(p.x, p.y, p.z, 1.0);
        let (x, y) = (c.x / c.w, c.y / c.w);
        ((x + 1.0) / 2.0 * w, (1.0 - y) / 2.0 * h)
    }
}

/// How far a pixel's colour is from `rgb`'s hue: the angle between them.
fn hue_angle(px: [u8; 3], rgb: [f64; 3]) -> f64 {
    let a = DVec3::new(px[0] as f64, px[1] as f64, px[2] as f64).normalize_or_zero();
    a.dot(DVec3::from_array(rgb).normalize())
        .clamp(-1.0, 1.0)
        .acos()
}

/// Two beads of two types, paused at their start, drawn where the page's
/// own camera puts them, in their types' colours, with the background
/// between them; the readout shows the run's step.
#[test]
#[ignore = "needs chromium: .ci/run installs it and runs this"]
fn the_page_draws_each_particle_at_its_projected_centre() {
    let text = SceneBuilder::new()
        .dt(1.0e-5)
        .steps(1_000_000)
        .gravity([0.0; 3])
        .domain([0.0; 3], [0.1; 3])
        .material("m")
        .contact("m", "m", Contact::linear(1.0e3).restitution(0.5))
        .sphere_type("a", 0.01, 2500.0, "m")
        .sphere_type("b", 0.01, 2500.0, "m")
        .particles(Particles::list("a").at([0.03, 0.05, 0.05]))
        .particles(Particles::list("b").at([0.07, 0.05, 0.05]))
        .to_toml();
    let centres = [DVec3::new(0.03, 0.05, 0.05), DVec3::new(0.07, 0.05, 0.05)];
    let (url, _) = live_run(&text, true, "127.0.0.1:0", &ViewOptions::default());
    let mut b = Browser::open(&url);
    let t = Instant::now();
    while b.eval("window.blazeView && blazeView.framesReceived > 0 && !blazeView.dirty")
        != json!(true)
    {
        assert!(t.elapsed() < WAIT, "no frame drawn");
        std::thread::sleep(Duration::from_millis(100));
    }
    let readout = b.eval("document.getElementById('readout').textContent");
    assert!(
        readout.as_str().is_some_and(|r| r.contains("step   0")),
        "{readout}"
    );
    let cam = b.eval("blazeView.cam");
    let (w, h, rgb) = b.screenshot();
    assert_eq!((w, h), SIZE);
    let at = |(x, y): (f64, f64)| {
        let i = 3 * (y.round() as usize * w as usize + x.round() as usize);
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    let project = projection(&cam, w as f64, h as f64);
    for (c, colour) in centres.iter().zip([ORANGE, BLUE]) {
        let px = at(project(*c));
        assert!(
            hue_angle(px, colour) < 0.12 && hue_angle(px, BACKGROUND) > 0.12,
            "pixel {px:?} at {:?} is not the type's colour {colour:?}",
            project(*c)
        );
    }
    let between = at(project(0.5 * (centres[0] + centres[1])));
    assert!(
        between.iter().all(|&v| v < 50),
        "between the beads: {between:?}"
    );
    controls_steer_the_run(&mut b);
}

/// The readout's step, as the page shows it.
fn shown_step(b: &mut Browser) -> u64 {
    let r = b.eval("document.getElementById('readout').textContent");
    let text = r.as_str().unwrap_or_default().to_string();
    text.strip_prefix("step")
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step in the readout: {text}"))
}

fn until(b: &mut Browser, what: &str, mut f: impl FnMut(&mut Browser) -> bool) {
    let t = Instant::now();
    while !f(b) {
        if t.elapsed() > WAIT {
            let r = b.eval("document.getElementById('readout').textContent + ' | ' + document.getElementById('status').textContent");
            panic!("timed out waiting for {what}; the page shows {r}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The page's buttons: tilt changes the gravity the run reports back,
/// resume starts the step counter, pause stops it.
fn controls_steer_the_run(b: &mut Browser) {
    let click =
        |b: &mut Browser, id: &str| b.eval(&format!("document.getElementById('{id}').click()"));
    // The inputs start at the scene's gravity (none).
    let gz = b.eval("document.getElementById('gz').value");
    assert_eq!(gz, json!("0"), "the page's gravity inputs");
    b.eval("document.getElementById('gx').value = '2.5'");
    click(b, "tilt");
    until(b, "the tilted gravity", |b| {
        let r = b.eval("document.getElementById('readout').textContent");
        r.as_str().is_some_and(|t| t.contains("g      2.500"))
    });
    click(b, "resume");
    until(b, "steps", |b| shown_step(b) > 0);
    click(b, "pause");
    until(b, "the pause", |b| {
        let r = b.eval("document.getElementById('readout').textContent");
        r.as_str().is_some_and(|t| t.contains("(paused)"))
    });
    let at = shown_step(b);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(shown_step(b), at, "a paused run stepped");
    assert!(at < 1_000_000, "the run ended before the pause ({at})");
}

/// The scene's run on the CPU with its view at `addr`, paused at step 0
/// if `paused`: the page's URL and the run's outputs. The run is left
/// behind when the test ends.
fn live_run(text: &str, paused: bool, addr: &str, opts: &ViewOptions) -> (String, PathBuf) {
    let Scene { model, output } = Scene::parse(text, "browser", &LoadOptions::default()).unwrap();
    let scene = ViewScene::from_model(&model);
    let server = ViewServer::start(addr.parse().unwrap(), scene, opts).unwrap();
    let url = server.url();
    let live = LiveView::new(server, model.gravity, model.domain);
    let mut live = if paused { live.paused() } else { live };
    let dir = std::env::temp_dir().join(format!(
        "blaze-browser-{}-{}",
        std::process::id(),
        url.split(':').nth(2).unwrap_or("0").trim_end_matches('/')
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions {
        out_dir: dir.clone(),
        device: Device::Cpu,
        precision: Precision::F32,
        resume: None,
        wall_limit: None,
    };
    std::thread::spawn(move || run_model_observed(&model, &output, &opts, &mut |_| {}, &mut live));
    (url, dir)
}

/// Two beads in a box of 0.1 m over a floor plane, no gravity; the
/// second moves and spins.
fn two_beads_on_a_floor() -> String {
    SceneBuilder::new()
        .dt(1.0e-5)
        .steps(1_000_000)
        .gravity([0.0; 3])
        .domain([0.0; 3], [0.1; 3])
        .material("m")
        .contact("m", "m", Contact::linear(1.0e3).restitution(0.5))
        .sphere_type("a", 0.01, 2500.0, "m")
        .sphere_type("b", 0.01, 2500.0, "m")
        .wall(Wall::floor("m"))
        .particles(Particles::list("a").at([0.03, 0.05, 0.05]))
        .particles(
            Particles::list("b")
                .at([0.07, 0.05, 0.05])
                .velocity([0.012, -0.034, 0.0056])
                .angular_velocity([1.5, -2.25, 3.125]),
        )
        .to_toml()
}

fn pixel(shot: &(u32, u32, Vec<u8>), (x, y): (f64, f64)) -> [u8; 3] {
    let (w, h, rgb) = shot;
    assert!(
        x >= 0.0 && y >= 0.0 && x < *w as f64 && y < *h as f64,
        "({x}, {y}) off the image"
    );
    let i = 3 * (y.round() as usize * *w as usize + x.round() as usize);
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

fn near(px: [u8; 3], rgb: [f64; 3], tol: f64) -> bool {
    (0..3).all(|c| (px[c] as f64 - 255.0 * rgb[c]).abs() <= tol)
}

/// The numbers of a line of the inspect panel after its label.
fn panel_numbers(text: &str, label: &str) -> Vec<f64> {
    let line = text
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no {label} in the panel: {text}"));
    line[label.len()..]
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * b.abs().max(1e-3)
}

/// The floor plane is drawn across the domain and not past it, in the
/// walls' colour; colour by layer paints the beads by their id bands; a
/// click on the moving bead shows its exact state, as the
/// run's own snapshot of that moment has it.
#[test]
#[ignore = "needs chromium: .ci/run installs it and runs this"]
fn the_page_draws_the_floor_and_shows_a_clicked_particle() {
    let (url, dir) = live_run(
        &two_beads_on_a_floor(),
        true,
        "127.0.0.1:0",
        &ViewOptions::default(),
    );
    let mut b = Browser::open(&url);
    b.until_drawn();
    let cam = b.eval("blazeView.cam");
    let shot = b.screenshot();
    let project = projection(&cam, shot.0 as f64, shot.1 as f64);
    let on_floor = project(DVec3::new(0.085, 0.015, 0.0));
    let past_floor = project(DVec3::new(0.06, -0.03, 0.0));
    for p in [on_floor, past_floor] {
        assert!(b.canvas_at(p), "{p:?} is under a panel");
    }
    let (px, want) = (pixel(&shot, on_floor), wall_over_background());
    assert!(
        near(px, want, 6.0),
        "floor pixel {px:?}, wall colour {want:?}"
    );
    let px = pixel(&shot, past_floor);
    assert!(near(px, BACKGROUND, 3.0), "past the domain {px:?}");

    // Coloured by layer, the second of two beads is in band 3 of 6 (its
    // type's colour would be blue).
    b.eval("const c = document.getElementById('colour'); c.value = '2'; c.dispatchEvent(new Event('change'))");
    until(&mut b, "the redraw", |b| {
        b.eval("blazeView.dirty") == json!(false)
    });
    let layered = b.screenshot();
    let px = pixel(&layered, project(DVec3::new(0.07, 0.05, 0.05)));
    assert!(hue_angle(px, LAYER_3) < 0.12, "bead 1 by layer: {px:?}");

    // The run's snapshot of the paused step, against the panel.
    b.eval("document.getElementById('snapshot').click()");
    let snap = dir.join("snapshot_00000000.csv");
    until(&mut b, "the snapshot", |_| snap.is_file());
    let rows = read_particles(&snap).expect("the snapshot");
    let row = rows.iter().find(|r| r.id == 1).expect("bead 1");
    b.click_at(project(DVec3::from_array(row.pos)));
    until(&mut b, "the panel", |b| {
        b.eval("document.getElementById('inspect').dataset.id") == json!("1")
    });
    let text = b.eval("document.getElementById('inspect').textContent");
    let text = text.as_str().expect("panel text");
    assert!(text.starts_with("particle 1  b (type 1)"), "{text}");
    for (label, want) in [("pos", row.pos), ("vel", row.vel), ("angvel", row.angvel)] {
        let got = panel_numbers(text, label);
        assert_eq!(got.len(), 3, "{label}: {text}");
        for a in 0..3 {
            assert!(
                close(got[a], want[a]),
                "{label}[{a}]: {} vs {}",
                got[a],
                want[a]
            );
        }
    }
    let [vx, vy, vz] = row.vel;
    let speed = panel_numbers(text, "speed");
    assert!(
        close(speed[0], (vx * vx + vy * vy + vz * vz).sqrt()),
        "{text}"
    );
    // A click on the background shows nothing new.
    b.click_at(past_floor);
    std::thread::sleep(Duration::from_millis(300));
    let id = b.eval("document.getElementById('inspect').dataset.id");
    assert_eq!(id, json!("1"));
}

/// Beads held in a hopper by a gate that opens only at 1000 s: nothing
/// leaves until the page's gate button is pressed, then the discharge
/// readout appears and grows.
#[test]
#[ignore = "needs chromium: .ci/run installs it and runs this"]
fn the_gate_button_opens_the_hopper_and_discharge_begins() {
    let hopper = Wall::hopper([0.0; 3], [0.08, 0.08], [0.04, 0.04], 0.1, "m")
        .converging_height(0.03)
        .gate_open(1000.0);
    let text = SceneBuilder::new()
        .dt_auto()
        .duration(2000.0)
        .discharge(Discharge::below(-0.03).remove(true).window(0.1))
        .material("m")
        .contact(
            "m",
            "m",
            Contact::linear(1.0e4).restitution(0.3).friction(0.3),
        )
        .sphere_type("bead", 0.005, 2500.0, "m")
        .wall(hopper)
        .particles(
            Particles::grid("bead", [-0.03, -0.03, 0.04], 0.012, [6, 6, 3])
                .jitter(0.3)
                .seed(3),
        )
        .to_toml();
    let (url, _dir) = live_run(&text, false, "127.0.0.1:0", &ViewOptions::default());
    let mut b = Browser::open(&url);
    b.until_drawn();
    let meshes = b.eval("blazeView.scene.meshes.filter((m) => m.gate).length");
    assert_eq!(meshes, json!(1), "the gate is in the scene");
    let readout = |b: &mut Browser| {
        let r = b.eval("document.getElementById('readout').textContent");
        r.as_str().unwrap_or_default().to_string()
    };
    // Long enough for the beads to fall onto the gate.
    until(&mut b, "the beads on the gate", |b| shown_step(b) > 10_000);
    assert!(!readout(&mut b).contains("out "), "{}", readout(&mut b));
    b.eval("document.getElementById('gate').click()");
    until(&mut b, "the discharge", |b| {
        readout(b)
            .lines()
            .find_map(|l| l.strip_prefix("out"))
            .and_then(|l| l.split_whitespace().next()?.parse::<f64>().ok())
            .is_some_and(|m| m > 0.0)
    });
    let status = b.eval("document.getElementById('status').textContent");
    assert_eq!(status, json!("done: open_gate"));
}

/// Garbage and an unknown command sent from the page's own socket are
/// answered with an error shown on the page; the socket stays open and the
/// run keeps stepping.
#[test]
#[ignore = "needs chromium: .ci/run installs it and runs this"]
fn bad_messages_from_the_page_are_refused_and_the_run_goes_on() {
    let (url, _dir) = live_run(
        &two_beads_on_a_floor(),
        false,
        "127.0.0.1:0",
        &ViewOptions::default(),
    );
    let mut b = Browser::open(&url);
    b.until_drawn();
    let status = |b: &mut Browser| {
        let s = b.eval("document.getElementById('status').textContent + '|' + document.getElementById('status').className");
        s.as_str().unwrap_or_default().to_string()
    };
    for (message, reason) in [
        ("'{not json'", "not JSON"),
        (
            "JSON.stringify({ type: 'self_destruct' })",
            "unknown command type",
        ),
        (
            "JSON.stringify({ type: 'inspect', id: 2 })",
            "outside 0..=1",
        ),
    ] {
        b.eval(&format!("ws.send({message})"));
        until(&mut b, reason, |b| {
            let s = status(b);
            s.contains(reason) && s.ends_with("|error")
        });
        assert_eq!(b.eval("ws.readyState"), json!(1), "the socket closed");
    }
    let at = shown_step(&mut b);
    until(&mut b, "more steps", |b| shown_step(b) > at);
}

/// A server on every interface serves neither the page nor the stream
/// without its token, and both with it.
#[test]
#[ignore = "needs chromium: .ci/run installs it and runs this"]
fn a_public_server_refuses_the_page_and_the_stream_without_the_token() {
    let opts = ViewOptions {
        allow_remote: true,
        ..ViewOptions::default()
    };
    let (url, _dir) = live_run(&two_beads_on_a_floor(), true, "0.0.0.0:0", &opts);
    let (bare, _) = url.split_once('?').expect("a token in the URL");
    let mut b = Browser::open(bare);
    until(&mut b, "the refusal", |b| {
        b.eval("document.readyState === 'complete' && document.body.innerText")
            == json!("Forbidden")
    });
    assert_eq!(b.eval("typeof window.blazeView"), json!("undefined"));
    b.navigate(&url);
    b.until_drawn();
    let token = url.split_once("?token=").expect("token").1;
    let open = |b: &mut Browser, query: &str| {
        b.eval_await(&format!(
            "new Promise((done) => {{ const s = new WebSocket('ws://' + location.host + '/stream{query}'); \
             s.onopen = () => {{ s.close(); done('open'); }}; s.onerror = () => done('refused'); }})"
        ))
    };
    assert_eq!(open(&mut b, ""), json!("refused"));
    assert_eq!(open(&mut b, "?token=0123"), json!("refused"));
    assert_eq!(open(&mut b, &format!("?token={token}")), json!("open"));
}
