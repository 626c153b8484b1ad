//! Exact mass properties of a closed triangulated surface by the divergence
//! theorem: each triangle (a, b, c), oriented outwards, with the origin
//! spans a signed tetrahedron of volume `a . (b x c) / 6` and second moment
//! `det/120 (a a^T + b b^T + c c^T + s s^T)`, `s = a + b + c`. Summed, these
//! give the volume, the centre of mass and the covariance, and from it the
//! inertia tensor `I = tr(C) 1 - C` about the centre of mass. The principal
//! axes come from a Jacobi eigen-decomposition. f64; set-up only.

use crate::math::Vector3;

type V = glam::DVec3;

/// Volume, centre of mass and inertia tensor (per unit density) about the
/// centre of mass, as a symmetric 3x3 row-major matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    pub volume: f64,
    pub centroid: [f64; 3],
    pub inertia: [[f64; 3]; 3],
}

/// Mass properties of the closed surface made of `triangles` (outward
/// counter-clockwise vertex order), at unit density.
pub fn mass_properties<I: IntoIterator<Item = [[f64; 3]; 3]>>(triangles: I) -> MassProperties {
    let mut vol = 0.0;
    let mut first = V::ZERO;
    let mut cov = [[0.0f64; 3]; 3];
    for [a, b, c] in triangles {
        let (a, b, c) = (V::from_array(a), V::from_array(b), V::from_array(c));
        let det = Vector3::dot(a, Vector3::cross(b, c));
        vol += det / 6.0;
        first += (a + b + c) * (det / 24.0);
        let s = a + b + c;
        let (aa, bb, cc, ss) = (a.to_array(), b.to_array(), c.to_array(), s.to_array());
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] +=
                    det / 120.0 * (aa[i] * aa[j] + bb[i] * bb[j] + cc[i] * cc[j] + ss[i] * ss[j]);
            }
        }
    }
    let centroid = if vol != 0.0 { first / vol } else { V::ZERO };
    let g = centroid.to_array();
    // Parallel axis theorem on the covariance: C_com = C - V g g^T.
    for i in 0..3 {
        for j in 0..3 {
            cov[i][j] -= vol * g[i] * g[j];
        }
    }
    let tr = cov[0][0] + cov[1][1] + cov[2][2];
    let mut inertia = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inertia[i][j] = if i == j { tr - cov[i][j] } else { -cov[i][j] };
        }
    }
    MassProperties {
        volume: vol,
        centroid: g,
        inertia,
    }
}

/// Eigenvalues and eigenvectors (columns of the returned rotation, a proper
/// rotation with determinant +1) of a symmetric 3x3 matrix, by cyclic
/// Jacobi sweeps. Eigenvalues are sorted ascending.
pub fn symmetric_eigen(m: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..64 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let scale = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| {
        a[i][i]
            .partial_cmp(&a[j][j])
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    let vals = [a[idx[0]][idx[0]], a[idx[1]][idx[1]], a[idx[2]][idx[2]]];
    let mut r = [[0.0; 3]; 3];
    for row in 0..3 {
        for (col, &i) in idx.iter().enumerate() {
            r[row][col] = v[row][i];
        }
    }
    // Make it a proper rotation.
    let c0 = V::new(r[0][0], r[1][0], r[2][0]);
    let c1 = V::new(r[0][1], r[1][1], r[2][1]);
    let c2 = V::new(r[0][2], r[1][2], r[2][2]);
    if Vector3::dot(Vector3::cross(c0, c1), c2) < 0.0 {
        for row in r.iter_mut() {
            row[2] = -row[2];
        }
    }
    (vals, r)
}
