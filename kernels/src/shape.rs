//! Convex polyhedra as the kernels see them (the paper's Particle_Object,
//! section 2.1): vertices, faces as half-spaces (outward normal and plane
//! offset), each face's vertex order, edges with their two faces, and the
//! bounding radius, all in the principal body frame. Fixed-size arrays so
//! the table is `Pod` and fits GPU constant memory: 32 vertices, 32 faces,
//! 64 edges, 128 face-vertex slots (the paper caps shapes at 16 and 16).

use crate::math::{Scalar, V3};

pub const MAX_VERTICES: usize = 32;
pub const MAX_FACES: usize = 32;
pub const MAX_EDGES: usize = 64;
pub const MAX_FACE_SLOTS: usize = 128;

/// [`ConvexShape::edge_turn`]'s values.
pub const EDGE_OWN: u8 = 0;
pub const EDGE_SAME: u8 = 1;
pub const EDGE_OPPOSITE: u8 = 2;

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConvexShape<R: Scalar> {
    pub n_vertices: u32,
    pub n_faces: u32,
    pub n_edges: u32,
    /// How many runs of parallel edges [`ConvexShape::edge_turn`] marks;
    /// `n_edges` where no two edges are parallel.
    pub n_edge_runs: u32,
    pub bound_radius: R,
    pub vertices: [V3<R>; MAX_VERTICES],
    pub normals: [V3<R>; MAX_FACES],
    /// `normal . x = offset` on face k.
    pub offsets: [R; MAX_FACES],
    /// Face k's edges as a 64-bit mask (bit i: edge i borders face k), low
    /// word first, so that the edges with exactly one face in a set of
    /// faces are the XOR of those faces' masks.
    pub face_edges: [[u32; 2]; MAX_FACES],
    /// Each edge's arc on the Gauss map: the normals of the two faces it
    /// borders and their cross product (second by first). The normals are
    /// `normals[edge_faces[k]]` again, on purpose: posing an edge reads them
    /// in a row, 4-7 % faster on the CPU than through `edge_faces`.
    pub edge_gauss: [[V3<R>; 3]; MAX_EDGES],
    /// Vertex indices of each edge.
    pub edges: [[u8; 2]; MAX_EDGES],
    /// The faces of each edge, in `edge_gauss`'s order (the two normals are
    /// `normals[edge_faces[k][0]]` and `normals[edge_faces[k][1]]`), so that
    /// the edge query can test a face's side once for all its edges. An edge
    /// without two faces has `[0, 0]`: one face, never on both sides.
    pub edge_faces: [[u8; 2]; MAX_EDGES],
    /// Parallel edges are stored in runs, so that the edge query sorts the
    /// other body's faces once per run (a hexagonal prism's 18 edges have 4
    /// directions, a cube's 12 have 3). Edge k starts a run ([`EDGE_OWN`],
    /// so does edge 0), or its direction on the Gauss map is its run's
    /// first edge's ([`EDGE_SAME`]) or that negated ([`EDGE_OPPOSITE`]).
    pub edge_turn: [u8; MAX_EDGES],
    /// Face k's vertices, counter-clockwise from outside, are
    /// `face_slots[face_first[k] .. face_first[k] + face_len[k]]`.
    pub face_first: [u8; MAX_FACES],
    pub face_len: [u8; MAX_FACES],
    pub face_slots: [u8; MAX_FACE_SLOTS],
}

// SAFETY: repr(C): five 4-byte scalars, then 4-byte-aligned arrays of f32,
// u32 and glam Vec3, then byte arrays whose total (128 + 128 + 64 + 32 + 32 +
// 128 = 512) is a multiple of 4: no padding anywhere.
unsafe impl bytemuck::Zeroable for ConvexShape<f32> {}
unsafe impl bytemuck::Pod for ConvexShape<f32> {}
const _: () =
    assert!(core::mem::size_of::<ConvexShape<f32>>() == 20 + 384 + 384 + 128 + 256 + 2304 + 512);

impl<R: Scalar> ConvexShape<R> {
    #[inline(always)]
    pub fn vertex(&self, k: usize) -> Option<V3<R>> {
        if k < self.n_vertices as usize {
            self.vertices.get(k).copied()
        } else {
            None
        }
    }

    #[inline(always)]
    pub fn face(&self, k: usize) -> Option<(V3<R>, R)> {
        if k < self.n_faces as usize {
            Some((*self.normals.get(k)?, *self.offsets.get(k)?))
        } else {
            None
        }
    }

    /// The edges of face `k`, bit i for edge i.
    #[inline(always)]
    pub fn face_edges(&self, k: usize) -> u64 {
        match self.face_edges.get(k) {
            Some(&[lo, hi]) => lo as u64 | (hi as u64) << 32,
            None => 0,
        }
    }

    /// The faces of edge `k`.
    #[inline(always)]
    pub fn edge_faces(&self, k: usize) -> Option<(usize, usize)> {
        let f = self.edge_faces.get(k)?;
        Some((f[0] as usize, f[1] as usize))
    }

    /// Edge `k`'s [`ConvexShape::edge_turn`]; [`EDGE_OWN`] beyond the table.
    #[inline(always)]
    pub fn edge_turn(&self, k: usize) -> u8 {
        self.edge_turn.get(k).copied().unwrap_or(EDGE_OWN)
    }

    /// The two ends of edge `k`.
    #[inline(always)]
    pub fn edge_ends(&self, k: usize) -> Option<(V3<R>, V3<R>)> {
        if k >= self.n_edges as usize {
            return None;
        }
        let e = self.edges.get(k)?;
        Some((self.vertex(e[0] as usize)?, self.vertex(e[1] as usize)?))
    }

    /// Vertex `j` (in order) of face `k`.
    #[inline(always)]
    pub fn face_vertex(&self, k: usize, j: usize) -> Option<V3<R>> {
        let first = *self.face_first.get(k)? as usize;
        let slot = *self.face_slots.get(first + j)? as usize;
        self.vertex(slot)
    }

    #[inline(always)]
    pub fn face_len(&self, k: usize) -> usize {
        self.face_len.get(k).copied().unwrap_or(0) as usize
    }
}
