//! The latest-frame slot: the run replaces the frame, viewers take the
//! newest, and nobody waits for anybody. A frame is encoded at most once,
//! by the first viewer that sends it, so a run without viewers pays only
//! for building the [`Frame`]; likewise its decimated encoding, for the
//! viewers whose links are behind.

use std::sync::{Arc, Mutex, OnceLock};

use tungstenite::Bytes;

use crate::view::frame::Frame;

/// One published frame with its encoding, made on first use.
#[derive(Debug)]
pub struct Published {
    /// Counts publications from 1, so a viewer knows whether it has sent
    /// this one.
    pub seq: u64,
    frame: Arc<Frame>,
    bytes: OnceLock<Bytes>,
    decimated: OnceLock<Bytes>,
}

impl Published {
    /// The frame's step.
    pub fn step(&self) -> u64 {
        self.frame.step
    }

    /// The encoded frame; `Bytes` clones share one buffer.
    pub fn bytes(&self) -> Bytes {
        self.bytes
            .get_or_init(|| Bytes::from(self.frame.encode()))
            .clone()
    }

    /// The encoding of every k-th particle within `budget` bytes; the
    /// server has one budget, so one decimated encoding is kept.
    pub fn decimated(&self, budget: usize) -> Bytes {
        self.decimated
            .get_or_init(|| Bytes::from(self.frame.encode_decimated(budget)))
            .clone()
    }
}

/// Holds the newest frame.
#[derive(Debug, Default)]
pub struct FrameSlot {
    latest: Mutex<Option<Arc<Published>>>,
}

impl FrameSlot {
    /// Replaces the frame; the lock is held only to swap a pointer.
    pub fn publish(&self, frame: Arc<Frame>) {
        let mut latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        let seq = latest.as_ref().map_or(1, |p| p.seq + 1);
        *latest = Some(Arc::new(Published {
            seq,
            frame,
            bytes: OnceLock::new(),
            decimated: OnceLock::new(),
        }));
    }

    /// The newest frame if it is newer than `seen` (a `seq`, 0 for none).
    pub fn newer_than(&self, seen: u64) -> Option<Arc<Published>> {
        let latest = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest.as_ref().filter(|p| p.seq > seen).cloned()
    }
}
