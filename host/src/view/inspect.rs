//! Click-to-inspect: a viewer names a particle (the page picks it from the
//! frame it draws) and gets back that particle's exact state, read by the
//! run between two steps, or from the rows a replay serves.
//!
//! The run only answers what is waiting when it passes by: it never waits
//! for a viewer, and a viewer's newest question replaces its older one,
//! so the waiting list is bounded by the number of viewers.

use std::sync::{Mutex, OnceLock};

use crate::backend::ParticleRow;

/// The questions waiting for the run and the answers waiting for their
/// sessions, each keyed by the asking session's number.
#[derive(Debug, Default)]
pub struct Inspector {
    requests: Mutex<Vec<(u64, u32)>>,
    replies: Mutex<Vec<(u64, String)>>,
    /// A replay's rows (by id) and step: answered at once, no run asked.
    fixed: OnceLock<(u64, Vec<ParticleRow>)>,
}

impl Inspector {
    /// Session `client` asks for particle `id` (already checked against
    /// the scene's count).
    pub fn ask(&self, client: u64, id: u32) {
        if let Some((step, rows)) = self.fixed.get() {
            if let Some(r) = rows.iter().find(|r| r.id == id) {
                self.answer(client, particle_json(r, *step));
            }
            return;
        }
        let mut q = self.requests.lock().unwrap_or_else(|e| e.into_inner());
        q.retain(|&(c, _)| c != client);
        q.push((client, id));
    }

    /// Every waiting question, for the run to answer.
    pub fn take_requests(&self) -> Vec<(u64, u32)> {
        let mut q = self.requests.lock().unwrap_or_else(|e| e.into_inner());
        std::mem::take(&mut *q)
    }

    /// The answer for session `client`, replacing one it has not sent yet.
    pub fn answer(&self, client: u64, reply: String) {
        let mut r = self.replies.lock().unwrap_or_else(|e| e.into_inner());
        r.retain(|(c, _)| *c != client);
        r.push((client, reply));
    }

    /// Session `client`'s answer, if one came.
    pub fn reply_for(&self, client: u64) -> Option<String> {
        let mut r = self.replies.lock().unwrap_or_else(|e| e.into_inner());
        let at = r.iter().position(|(c, _)| *c == client)?;
        Some(r.swap_remove(at).1)
    }

    /// A session that ends drops what it asked and what it was sent.
    pub fn forget(&self, client: u64) {
        let mut q = self.requests.lock().unwrap_or_else(|e| e.into_inner());
        q.retain(|&(c, _)| c != client);
        drop(q);
        let mut r = self.replies.lock().unwrap_or_else(|e| e.into_inner());
        r.retain(|(c, _)| *c != client);
    }

    /// Serves `rows` at `step` for every question from now on (a replay).
    pub fn fix(&self, step: u64, rows: Vec<ParticleRow>) {
        let _ = self.fixed.set((step, rows));
    }
}

/// The `particle` message: one particle's state at `step`. A removed
/// particle (bit 31 of its type) says so, with its type without the bit.
pub fn particle_json(r: &ParticleRow, step: u64) -> String {
    let [vx, vy, vz] = r.vel;
    serde_json::json!({
        "type": "particle",
        "step": step,
        "id": r.id,
        "ptype": r.ptype & !(1 << 31),
        "removed": r.ptype & (1 << 31) != 0,
        "pos": r.pos,
        "vel": r.vel,
        "speed": (vx * vx + vy * vy + vz * vz).sqrt(),
        "angvel": r.angvel,
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: u32) -> ParticleRow {
        ParticleRow {
            id,
            ptype: 1,
            pos: [0.1, 0.2, 0.3],
            vel: [3.0, 0.0, 4.0],
            quat: [1.0, 0.0, 0.0, 0.0],
            angvel: [0.0, 7.0, 0.0],
        }
    }

    #[test]
    fn the_newest_question_of_a_session_wins_and_answers_find_their_session() {
        let i = Inspector::default();
        i.ask(1, 5);
        i.ask(2, 6);
        i.ask(1, 7);
        let mut q = i.take_requests();
        q.sort_unstable();
        assert_eq!(q, vec![(1, 7), (2, 6)]);
        assert!(i.take_requests().is_empty());
        i.answer(2, "b".into());
        assert_eq!(i.reply_for(1), None);
        assert_eq!(i.reply_for(2).as_deref(), Some("b"));
        assert_eq!(i.reply_for(2), None);
    }

    #[test]
    fn a_replay_answers_at_once_from_its_rows() {
        let i = Inspector::default();
        i.fix(40, vec![row(0), row(3)]);
        i.ask(9, 3);
        assert!(i.take_requests().is_empty());
        let v: serde_json::Value = serde_json::from_str(&i.reply_for(9).unwrap()).unwrap();
        assert_eq!(v["id"], 3);
        assert_eq!(v["step"], 40);
        assert_eq!(v["speed"], 5.0);
        assert_eq!(v["angvel"][1], 7.0);
        assert_eq!(v["removed"], false);
    }
}
