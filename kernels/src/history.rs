//! The contact store: what each particle remembers of its contacts between
//! steps, for the contact laws with history (`contact_model`).
//!
//! Each particle owns a row of `slots` [`ContactHistory`] records, one per
//! current contact, keyed by whom the contact is with: the partner's stable
//! scene id plus one (which survives every re-sort; [`particle_key`]), or
//! a wall feature
//! ([`wall_key`]). The store is double-buffered: a step's force passes read
//! the rows the previous step wrote and write new ones, so no pass reads
//! what another thread writes, and no pass needs atomics. A pair is seen
//! from both sides, as every flat contact is, and each side keeps its own
//! record; both evolve by the same formula from negated inputs.
//!
//! Rows are indexed by the particle's slot. After a re-sort the old rows
//! are read through the sort's permutation (`remap`), so the store moves
//! with the particles without a pass of its own. A contact beyond `slots`
//! is evaluated from a fresh record and not kept: the statistics count it
//! ([`overflow`]) and the run warns.

use crate::contact_model::ContactHistory;
use crate::math::Scalar;

/// `partner` of a free slot: zeroed memory is an empty store.
pub const NO_PARTNER: u32 = 0;
/// Bit of `partner` set for a wall feature.
pub const WALL_KEY: u32 = 1 << 31;
/// Wall features (vertices, edges) per wall item in a key.
const FEATURE_BITS: u32 = 8;

/// The key of the particle of stable scene id `id`.
#[inline(always)]
pub fn particle_key(id: u32) -> u32 {
    id.wrapping_add(1)
}

/// The key of feature `feature` (a polyhedron vertex, or 0 for a sphere)
/// of wall item `item` (a plane's index, or the plane count plus a mesh
/// triangle's index).
#[inline(always)]
pub fn wall_key(item: u32, feature: u32) -> u32 {
    WALL_KEY | (item << FEATURE_BITS) | (feature & ((1 << FEATURE_BITS) - 1))
}

/// What a contact law reads from and writes to the store.
pub trait ContactMemory<R: Scalar> {
    /// Whether there is a store: without one, the history-free law runs.
    const ON: bool;
    /// The record of the contact with `partner`; a fresh one if it is new.
    fn recall(&self, partner: u32) -> ContactHistory<R>;
    /// Keeps `h` as this step's record of one contact.
    fn keep(&mut self, h: ContactHistory<R>);
    /// Whether springs grow this pass (not in the evaluation that gives a
    /// run's initial accelerations, as LAMMPS' setup does not).
    fn advances(&self) -> bool;
}

/// No store: scenes whose laws have no memory.
pub struct NoMemory;

impl<R: Scalar> ContactMemory<R> for NoMemory {
    const ON: bool = false;
    #[inline(always)]
    fn recall(&self, _partner: u32) -> ContactHistory<R> {
        ContactHistory::ZERO
    }
    #[inline(always)]
    fn keep(&mut self, _h: ContactHistory<R>) {}
    #[inline(always)]
    fn advances(&self) -> bool {
        false
    }
}

/// One particle's rows: last step's (read) and this step's (written).
pub struct Row<'a, R: Scalar> {
    pub old: &'a [ContactHistory<R>],
    pub new: &'a mut [ContactHistory<R>],
    /// Contacts met so far this step (those past `new.len()` were lost).
    pub n: u32,
    pub advance: bool,
}

impl<R: Scalar> ContactMemory<R> for Row<'_, R> {
    const ON: bool = true;
    #[inline(always)]
    fn recall(&self, partner: u32) -> ContactHistory<R> {
        for h in self.old {
            if h.partner == partner {
                return *h;
            }
        }
        ContactHistory {
            partner,
            ..ContactHistory::ZERO
        }
    }
    #[inline(always)]
    fn keep(&mut self, h: ContactHistory<R>) {
        if let Some(slot) = self.new.get_mut(self.n as usize) {
            *slot = h;
        }
        self.n += 1;
    }
    #[inline(always)]
    fn advances(&self) -> bool {
        self.advance
    }
}

impl<R: Scalar> Row<'_, R> {
    /// Marks the slots this step left unused as free: the last pass over a
    /// particle's contacts calls it.
    #[inline(always)]
    pub fn close(self) {
        let used = (self.n as usize).min(self.new.len());
        if let Some(rest) = self.new.get_mut(used..) {
            for h in rest {
                h.partner = NO_PARTNER;
            }
        }
    }
}

/// Contacts of one particle that found no free slot, from its counts: its
/// records of particle contacts (near ones too,
/// [`ContactSum::records`](crate::forces::ContactSum::records)) and
/// of wall contacts.
#[inline(always)]
pub fn overflow(contacts: u32, wall_contacts: u32, slots: u32) -> u32 {
    (contacts + wall_contacts).saturating_sub(slots)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(partner: u32, x: f64) -> ContactHistory<f64> {
        ContactHistory {
            partner,
            twist: x,
            ..ContactHistory::ZERO
        }
    }

    #[test]
    fn a_row_recalls_by_partner_and_frees_what_it_did_not_keep() {
        let old = [
            record(7, 1.0),
            record(wall_key(2, 3), 2.0),
            record(NO_PARTNER, 9.0),
        ];
        let mut new = [record(1, 5.0); 3];
        let mut row = Row {
            old: &old,
            new: &mut new,
            n: 0,
            advance: true,
        };
        assert_eq!(row.recall(wall_key(2, 3)).twist, 2.0);
        assert_eq!(row.recall(7).twist, 1.0);
        // A new contact starts from nothing, under its own key.
        let fresh = row.recall(8);
        assert_eq!((fresh.partner, fresh.twist), (8, 0.0));
        row.keep(record(8, 3.0));
        row.close();
        assert_eq!(new[0], record(8, 3.0));
        assert_eq!(new[1].partner, NO_PARTNER);
        assert_eq!(new[2].partner, NO_PARTNER);
    }

    #[test]
    fn a_full_row_counts_what_it_drops() {
        let mut new = [ContactHistory::<f64>::ZERO; 2];
        let mut row = Row {
            old: &[],
            new: &mut new,
            n: 0,
            advance: true,
        };
        for k in 0..3 {
            row.keep(record(k, k as f64));
        }
        assert_eq!(row.n, 3);
        assert_eq!(new[1].partner, 1);
        assert_eq!(overflow(2, 1, 2), 1);
        assert_eq!(overflow(1, 0, 2), 0);
    }

    #[test]
    fn wall_keys_never_name_a_particle() {
        assert!(wall_key(0, 0) & WALL_KEY != 0);
        assert_ne!(wall_key(1, 0), wall_key(0, 1));
        assert_ne!(wall_key(5, 31), NO_PARTNER);
    }
}
