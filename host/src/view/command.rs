//! Steering: the commands a viewer sends, their validation, and the queue
//! the run loop drains between steps.
//!
//! A command is one JSON text message, `{"type": NAME, ...fields}`:
//!
//! | type | fields | meaning |
//! | --- | --- | --- |
//! | `pause`, `resume` | | stop or restart stepping |
//! | `step` | `steps` (1 to [`MAX_SINGLE_STEPS`], default 1) | advance that many steps, then pause |
//! | `max_steps_per_frame` | `steps` (0: no limit, up to [`MAX_STEPS_PER_FRAME`]) | run at most that many steps between published frames |
//! | `open_gate` | `gate` (a gate's name; default: every gate) | open a gate now |
//! | `gravity` | `g`: `[x, y, z]` (m/s², finite, at most [`MAX_GRAVITY`]) | tilt gravity |
//! | `save_snapshot`, `save_png` | | write a snapshot or a rendered frame into the run's outputs |
//! | `inspect` | `id` (a particle's id, below the scene's count) | send back that particle's exact state (`crate::view::inspect`); not queued for the run's steering |
//! | `drawn` | `step` (the frame's step) | the page has drawn the last frame it was sent; from a viewer that has said it once, the next frame waits for it (`crate::view::client`); not queued and not answered |
//!
//! Anything else (not JSON, not an object, an unknown type or field, a
//! value out of range, more than [`MAX_MESSAGE_BYTES`]) is refused with a
//! [`CommandError`], which the server sends back to that client alone.

use std::collections::VecDeque;
use std::sync::Mutex;

use serde_json::{Map, Value};

/// Largest command message accepted.
pub const MAX_MESSAGE_BYTES: usize = 4096;
/// Most steps one `step` command may ask for.
pub const MAX_SINGLE_STEPS: u64 = 1_000_000;
/// Largest `max_steps_per_frame`.
pub const MAX_STEPS_PER_FRAME: u64 = 1_000_000_000;
/// Largest |g| a tilt may set (m/s²): a hundred times the Earth's.
pub const MAX_GRAVITY: f64 = 981.0;
/// Commands waiting at most; past it the run is not draining and a viewer
/// is refused rather than growing the queue without bound.
pub const MAX_QUEUED: usize = 256;

/// A validated steering command.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    Pause,
    Resume,
    /// Advance this many steps, then pause.
    Step {
        steps: u64,
    },
    /// At most this many steps between published frames; `None`: no limit.
    MaxStepsPerFrame(Option<u64>),
    /// Open the named gate, or every gate with `None`.
    OpenGate {
        gate: Option<String>,
    },
    /// The new gravity vector (m/s²).
    Gravity([f64; 3]),
    SaveSnapshot,
    SavePng,
    /// Send this particle's state to the asking viewer.
    Inspect {
        id: u32,
    },
    /// The viewer has drawn the frame of this step.
    Drawn {
        step: u64,
    },
}

/// Why a message was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("message of {0} bytes: the limit is {MAX_MESSAGE_BYTES}")]
    Oversize(usize),
    #[error("not JSON: {0}")]
    Malformed(String),
    #[error("a command is a JSON object with a string field \"type\"")]
    NotACommand,
    #[error("unknown command type {0:?}")]
    UnknownType(String),
    #[error("command {command:?} has no field {field:?}")]
    UnknownField { command: String, field: String },
    #[error("command {command:?}, field {field:?}: {reason}")]
    BadValue {
        command: String,
        field: String,
        reason: String,
    },
    #[error("{MAX_QUEUED} commands are waiting for the run; try again")]
    QueueFull,
    #[error("binary messages are not commands; send JSON text")]
    Binary,
}

/// What a command may refer to, from the scene being viewed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CommandContext {
    /// The names of the scene's gates.
    pub gates: Vec<String>,
    /// Particles in the scene: ids run below it.
    pub n_particles: usize,
}

struct Fields<'a> {
    command: &'a str,
    map: &'a Map<String, Value>,
}

impl Fields<'_> {
    fn bad(&self, field: &str, reason: impl Into<String>) -> CommandError {
        CommandError::BadValue {
            command: self.command.to_string(),
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    /// Refuses any field outside `allowed` (and `type`).
    fn only(&self, allowed: &[&str]) -> Result<(), CommandError> {
        match self
            .map
            .keys()
            .find(|k| *k != "type" && !allowed.contains(&k.as_str()))
        {
            Some(k) => Err(CommandError::UnknownField {
                command: self.command.to_string(),
                field: k.clone(),
            }),
            None => Ok(()),
        }
    }

    fn integer(&self, field: &str, default: u64, range: (u64, u64)) -> Result<u64, CommandError> {
        let Some(v) = self.map.get(field) else {
            return Ok(default);
        };
        let n = v
            .as_u64()
            .ok_or_else(|| self.bad(field, format!("{v} is not a non-negative integer")))?;
        if n < range.0 || n > range.1 {
            return Err(self.bad(field, format!("{n} is outside {}..={}", range.0, range.1)));
        }
        Ok(n)
    }

    fn vector(&self, field: &str) -> Result<[f64; 3], CommandError> {
        let v = self
            .map
            .get(field)
            .ok_or_else(|| self.bad(field, "missing"))?;
        let xs: Vec<f64> = v
            .as_array()
            .filter(|a| a.len() == 3)
            .and_then(|a| a.iter().map(Value::as_f64).collect())
            .ok_or_else(|| self.bad(field, format!("{v} is not an array of three numbers")))?;
        Ok([xs[0], xs[1], xs[2]])
    }
}

impl Command {
    /// Parses and validates one text message.
    pub fn parse(text: &str, ctx: &CommandContext) -> Result<Command, CommandError> {
        if text.len() > MAX_MESSAGE_BYTES {
            return Err(CommandError::Oversize(text.len()));
        }
        let value: Value =
            serde_json::from_str(text).map_err(|e| CommandError::Malformed(e.to_string()))?;
        let map = value.as_object().ok_or(CommandError::NotACommand)?;
        let command = map
            .get("type")
            .and_then(Value::as_str)
            .ok_or(CommandError::NotACommand)?;
        let f = Fields { command, map };
        let allowed: &[&str] = match command {
            "step" | "max_steps_per_frame" => &["steps"],
            "open_gate" => &["gate"],
            "gravity" => &["g"],
            "inspect" => &["id"],
            "drawn" => &["step"],
            _ => &[],
        };
        f.only(allowed)?;
        match command {
            "pause" => Ok(Command::Pause),
            "resume" => Ok(Command::Resume),
            "save_snapshot" => Ok(Command::SaveSnapshot),
            "save_png" => Ok(Command::SavePng),
            "drawn" => parse_drawn(&f),
            "step" => Ok(Command::Step {
                steps: f.integer("steps", 1, (1, MAX_SINGLE_STEPS))?,
            }),
            "max_steps_per_frame" => {
                let n = f.integer("steps", 0, (0, MAX_STEPS_PER_FRAME))?;
                Ok(Command::MaxStepsPerFrame((n > 0).then_some(n)))
            }
            "open_gate" => parse_gate(&f, ctx),
            "gravity" => parse_gravity(&f),
            "inspect" => parse_inspect(&f, ctx),
            other => Err(CommandError::UnknownType(other.to_string())),
        }
    }

    /// The command as one canonical JSON line, for the run's log of
    /// steering (so that a steered run can be repeated).
    pub fn to_json(&self) -> String {
        let v = match self {
            Command::Pause => serde_json::json!({"type": "pause"}),
            Command::Resume => serde_json::json!({"type": "resume"}),
            Command::Step { steps } => serde_json::json!({"type": "step", "steps": steps}),
            Command::MaxStepsPerFrame(n) => {
                serde_json::json!({"type": "max_steps_per_frame", "steps": n.unwrap_or(0)})
            }
            Command::OpenGate { gate: Some(g) } => {
                serde_json::json!({"type": "open_gate", "gate": g})
            }
            Command::OpenGate { gate: None } => serde_json::json!({"type": "open_gate"}),
            Command::Gravity(g) => serde_json::json!({"type": "gravity", "g": g}),
            Command::SaveSnapshot => serde_json::json!({"type": "save_snapshot"}),
            Command::SavePng => serde_json::json!({"type": "save_png"}),
            Command::Inspect { id } => serde_json::json!({"type": "inspect", "id": id}),
            Command::Drawn { step } => serde_json::json!({"type": "drawn", "step": step}),
        };
        v.to_string()
    }
}

fn parse_gate(f: &Fields, ctx: &CommandContext) -> Result<Command, CommandError> {
    if ctx.gates.is_empty() {
        return Err(f.bad("gate", "the scene has no gate"));
    }
    let gate = match f.map.get("gate") {
        None => None,
        Some(Value::String(g)) if ctx.gates.contains(g) => Some(g.clone()),
        Some(v) => {
            let known = ctx.gates.join(", ");
            return Err(f.bad("gate", format!("{v} is not a gate of the scene ({known})")));
        }
    };
    Ok(Command::OpenGate { gate })
}

fn parse_inspect(f: &Fields, ctx: &CommandContext) -> Result<Command, CommandError> {
    if !f.map.contains_key("id") {
        return Err(f.bad("id", "missing"));
    }
    let last = (ctx.n_particles as u64).min(u64::from(u32::MAX));
    if last == 0 {
        return Err(f.bad("id", "the scene has no particle"));
    }
    let id = f.integer("id", 0, (0, last - 1))?;
    // In range of u32: `last` is at most u32::MAX.
    Ok(Command::Inspect { id: id as u32 })
}

fn parse_drawn(f: &Fields) -> Result<Command, CommandError> {
    if !f.map.contains_key("step") {
        return Err(f.bad("step", "missing"));
    }
    Ok(Command::Drawn {
        step: f.integer("step", 0, (0, u64::MAX))?,
    })
}

fn parse_gravity(f: &Fields) -> Result<Command, CommandError> {
    let g = f.vector("g")?;
    let norm = g.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !(norm <= MAX_GRAVITY) {
        return Err(f.bad("g", format!("|g| = {norm} m/s² is above {MAX_GRAVITY}")));
    }
    Ok(Command::Gravity(g))
}

/// The queue between the viewers and the run: clients push validated
/// commands, the run loop drains them between steps, in arrival order.
#[derive(Debug, Default)]
pub struct Steering {
    queue: Mutex<VecDeque<Command>>,
}

impl Steering {
    /// Queues a command, or refuses it when [`MAX_QUEUED`] are waiting.
    pub fn push(&self, c: Command) -> Result<(), CommandError> {
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        if q.len() >= MAX_QUEUED {
            return Err(CommandError::QueueFull);
        }
        q.push_back(c);
        Ok(())
    }

    /// Every waiting command, oldest first.
    pub fn drain(&self) -> Vec<Command> {
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        q.drain(..).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> CommandContext {
        CommandContext {
            gates: vec!["gate".into()],
            n_particles: 10,
        }
    }
    fn parse(s: &str) -> Result<Command, CommandError> {
        Command::parse(s, &ctx())
    }

    #[test]
    fn every_command_parses_and_prints_back() {
        let cases = [
            (r#"{"type":"pause"}"#, Command::Pause),
            (r#"{"type":"resume"}"#, Command::Resume),
            (r#"{"type":"step"}"#, Command::Step { steps: 1 }),
            (r#"{"type":"step","steps":25}"#, Command::Step { steps: 25 }),
            (
                r#"{"type":"max_steps_per_frame","steps":0}"#,
                Command::MaxStepsPerFrame(None),
            ),
            (
                r#"{"type":"max_steps_per_frame","steps":40}"#,
                Command::MaxStepsPerFrame(Some(40)),
            ),
            (r#"{"type":"open_gate"}"#, Command::OpenGate { gate: None }),
            (
                r#"{"type":"open_gate","gate":"gate"}"#,
                Command::OpenGate {
                    gate: Some("gate".into()),
                },
            ),
            (
                r#"{"type":"gravity","g":[1,0,-9.81]}"#,
                Command::Gravity([1.0, 0.0, -9.81]),
            ),
            (r#"{"type":"save_snapshot"}"#, Command::SaveSnapshot),
            (r#"{"type":"save_png"}"#, Command::SavePng),
            (r#"{"type":"inspect","id":9}"#, Command::Inspect { id: 9 }),
            (r#"{"type":"drawn","step":12}"#, Command::Drawn { step: 12 }),
        ];
        for (text, want) in cases {
            let got = parse(text).unwrap();
            assert_eq!(got, want, "{text}");
            assert_eq!(parse(&got.to_json()).unwrap(), want, "{text} printed back");
        }
    }

    #[test]
    fn bad_messages_say_why() {
        assert!(matches!(parse("{pause"), Err(CommandError::Malformed(_))));
        assert_eq!(parse("[1,2]"), Err(CommandError::NotACommand));
        assert_eq!(parse(r#"{"type":3}"#), Err(CommandError::NotACommand));
        assert_eq!(
            parse(r#"{"type":"launch"}"#),
            Err(CommandError::UnknownType("launch".into()))
        );
        assert!(matches!(
            parse(r#"{"type":"pause","now":true}"#),
            Err(CommandError::UnknownField { .. })
        ));
        let oversize = format!(
            r#"{{"type":"pause","pad":"{}"}}"#,
            "x".repeat(MAX_MESSAGE_BYTES)
        );
        assert_eq!(
            parse(&oversize),
            Err(CommandError::Oversize(oversize.len()))
        );
    }

    #[test]
    fn out_of_range_values_are_refused() {
        for text in [
            r#"{"type":"step","steps":0}"#,
            r#"{"type":"step","steps":-3}"#,
            r#"{"type":"step","steps":1.5}"#,
            r#"{"type":"step","steps":10000001}"#,
            r#"{"type":"max_steps_per_frame","steps":1e12}"#,
            r#"{"type":"gravity","g":[0,0,-1e4]}"#,
            r#"{"type":"gravity","g":[0,0]}"#,
            r#"{"type":"gravity","g":[0,"a",0]}"#,
            r#"{"type":"gravity"}"#,
            r#"{"type":"open_gate","gate":"door"}"#,
            r#"{"type":"inspect","id":10}"#,
            r#"{"type":"inspect","id":-1}"#,
            r#"{"type":"inspect"}"#,
            r#"{"type":"drawn"}"#,
            r#"{"type":"drawn","step":-1}"#,
        ] {
            assert!(
                matches!(parse(text), Err(CommandError::BadValue { .. })),
                "{text}"
            );
        }
        let no_gate = Command::parse(r#"{"type":"open_gate"}"#, &CommandContext::default());
        assert!(matches!(no_gate, Err(CommandError::BadValue { .. })));
    }

    #[test]
    fn the_queue_keeps_order_and_a_bound() {
        let s = Steering::default();
        s.push(Command::Pause).unwrap();
        s.push(Command::Step { steps: 2 }).unwrap();
        assert_eq!(s.drain(), vec![Command::Pause, Command::Step { steps: 2 }]);
        assert!(s.drain().is_empty());
        for _ in 0..MAX_QUEUED {
            s.push(Command::Resume).unwrap();
        }
        assert_eq!(s.push(Command::Pause), Err(CommandError::QueueFull));
        assert_eq!(s.drain().len(), MAX_QUEUED);
    }
}
