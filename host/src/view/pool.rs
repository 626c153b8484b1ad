//! Recycled frame buffers. A frame's particle bytes (14 MB at 10^6
//! particles) outlive the run's step: the slot and every session that
//! sends the frame hold it. A fresh vector for each frame would fault its
//! pages in anew on the run's thread every frame, so the bytes go back to
//! the [`BytePool`] they came from when the last holder lets go, and the
//! next frame is copied into memory already mapped.

use std::fmt;
use std::ops::Deref;
use std::sync::{Arc, Mutex};

/// Vectors kept for reuse. More than this many frames are rarely alive at
/// once (the slot's, one being sent, one being built); a spare beyond it is
/// freed.
const KEPT: usize = 4;

/// Spare buffers, shared by the bytes handed out from it.
#[derive(Clone, Debug, Default)]
pub struct BytePool(Arc<Mutex<Vec<Vec<u8>>>>);

impl BytePool {
    /// A spare vector as its last holder left it, or a new one. The
    /// stale contents are kept: a frame of the same size is copied over
    /// them without zeroing the buffer first.
    pub fn take(&self) -> Vec<u8> {
        let mut spare = self.0.lock().unwrap_or_else(|e| e.into_inner());
        spare.pop().unwrap_or_default()
    }

    /// `bytes`, to come back here when dropped.
    pub fn hold(&self, bytes: Vec<u8>) -> FrameBytes {
        FrameBytes {
            bytes,
            pool: Some(self.clone()),
        }
    }

    /// The spare vectors now.
    pub fn spare(&self) -> usize {
        self.0.lock().map_or(0, |s| s.len())
    }

    /// Keeps `v` for reuse (one not handed out, or back from its holders).
    pub fn give_back(&self, v: Vec<u8>) {
        let mut spare = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if spare.len() < KEPT {
            spare.push(v);
        }
    }
}

/// A frame's bytes, returned to their pool (if any) when dropped. Clones
/// are plain copies, outside any pool.
#[derive(Default)]
pub struct FrameBytes {
    bytes: Vec<u8>,
    pool: Option<BytePool>,
}

impl Deref for FrameBytes {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        &self.bytes
    }
}

impl From<Vec<u8>> for FrameBytes {
    fn from(bytes: Vec<u8>) -> Self {
        FrameBytes { bytes, pool: None }
    }
}

impl Clone for FrameBytes {
    fn clone(&self) -> Self {
        self.bytes.clone().into()
    }
}

impl PartialEq for FrameBytes {
    fn eq(&self, other: &Self) -> bool {
        self.bytes == other.bytes
    }
}

impl fmt::Debug for FrameBytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "FrameBytes({} bytes)", self.bytes.len())
    }
}

impl Drop for FrameBytes {
    fn drop(&mut self) {
        if let Some(pool) = self.pool.take() {
            pool.give_back(std::mem::take(&mut self.bytes));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dropped bytes come back whole, and the pool keeps at most `KEPT`.
    #[test]
    fn dropped_bytes_come_back() {
        let pool = BytePool::default();
        let mut v = pool.take();
        v.extend_from_slice(&[7u8; 1000]);
        let held = pool.hold(v);
        assert_eq!(held.len(), 1000);
        assert_eq!(pool.spare(), 0);
        let copy = held.clone();
        drop(held);
        assert_eq!(pool.spare(), 1);
        drop(copy);
        assert_eq!(pool.spare(), 1, "a clone is outside the pool");
        let again = pool.take();
        assert!(again.len() == 1000 && again.iter().all(|&b| b == 7));
        assert_eq!(pool.spare(), 0);
        let many: Vec<FrameBytes> = (0..KEPT + 2).map(|_| pool.hold(vec![0; 8])).collect();
        drop(many);
        assert_eq!(pool.spare(), KEPT);
    }
}
