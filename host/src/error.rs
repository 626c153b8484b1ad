//! The engine's error type. Input errors (scene files, options) are kept
//! apart from runtime and I/O failures so the CLI can exit with code 2 for
//! bad input.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scene file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    ReadScene {
        path: PathBuf,
        source: std::io::Error,
    },

    /// TOML syntax, an unknown field or a wrong type; `message` carries the
    /// line, column and snippet that the TOML parser gives.
    #[error("{file}: {message}")]
    SceneSyntax { file: String, message: String },

    /// A field holds a value the engine cannot accept.
    #[error("{file}: field `{field}` = {value}: {reason}")]
    SceneValue {
        file: String,
        field: String,
        value: String,
        reason: String,
    },

    /// A command-line option holds a value the engine cannot accept.
    #[error("option {option} = {value}: {reason}")]
    BadOption {
        option: String,
        value: String,
        reason: String,
    },

    /// Writing outputs failed.
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },

    /// The simulation itself failed (for example a non-finite state).
    #[error("simulation failed at step {step}: {reason}")]
    Simulation { step: u64, reason: String },

    /// A backend that is not available in this build or on this machine.
    #[error("{0}")]
    Backend(String),
}

impl Error {
    /// Whether the error is the user's input (scene file or option), which
    /// the CLI reports with exit code 2.
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            Error::ReadScene { .. }
                | Error::SceneSyntax { .. }
                | Error::SceneValue { .. }
                | Error::BadOption { .. }
        )
    }
}

pub type Result<T> = std::result::Result<T, Error>;
