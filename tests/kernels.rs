//! Exact cases for the kernels' pure functions.

use blaze_kernels::closed_form as cf;
use blaze_kernels::force_law::{contact_force, ContactGeom};
use blaze_kernels::grid::{cell_coords, hash_position, range_marks};
use blaze_kernels::integrate::rotate_orientation;
use blaze_kernels::params::{ContactParams, GridParams};
use blaze_kernels::Rotation;
use glam::{DQuat, DVec3};

/// Constant spin about z for t = 1 s is a rotation by |w| t: each step's dq
/// is an exact rotation, so only rounding separates the product from it.
#[test]
fn constant_spin_rotates_by_w_t() {
    let w = DVec3::new(0.0, 0.0, 2.0);
    let mut q = DQuat::IDENTITY;
    for _ in 0..1000 {
        q = rotate_orientation::<f64>(q, w, 1e-3);
    }
    let [qw, qx, qy, qz] = q.wxyz();
    assert!(
        (qw - 1.0f64.cos()).abs() < 1e-12 && (qz - 1.0f64.sin()).abs() < 1e-12,
        "{q:?}"
    );
    assert!(qx.abs() < 1e-15 && qy.abs() < 1e-15);
    // A body-frame x axis ends at angle 2 rad.
    let x = q.rotate(DVec3::X);
    assert!((x - DVec3::new(2.0f64.cos(), 2.0f64.sin(), 0.0)).length() < 1e-12);
    assert!((q.inverse_rotate(x) - DVec3::X).length() < 1e-12);
}

#[test]
fn restitution_and_damping_ratio_invert_each_other() {
    for e in [0.05, 0.1, 0.5, 0.9, 1.0] {
        let z = cf::damping_ratio_from_restitution(e);
        assert!((cf::restitution_from_damping_ratio(z) - e).abs() < 1e-12);
    }
    assert_eq!(cf::damping_ratio_from_restitution(1.0), 0.0);
    // Undamped critical step is 2 sqrt(m/k).
    assert!((cf::critical_time_step(100.0, 0.25, 0.0) - 0.1).abs() < 1e-15);
    // Undamped maximum overlap is v0 / w0.
    assert!((cf::max_overlap(2.0, 100.0, 1.0, 0.0) - 0.2).abs() < 1e-12);
}

#[test]
fn friction_is_capped_and_vanishes_without_slip() {
    let c = ContactGeom {
        normal12: DVec3::Z,
        depth: 1e-3,
        overlap: 1e-3,
        point: DVec3::ZERO,
        spread2: 0.0,
    };
    let p = ContactParams {
        kn: 1e4,
        eta: 0.0,
        mu: 0.5,
        gamma: 1e6,
        ..ContactParams::default()
    };
    // No relative velocity: only the spring.
    let f = contact_force::<f64, true>(&c, DVec3::ZERO, &p, 0.0);
    assert_eq!(f, DVec3::new(0.0, 0.0, -10.0));
    // Fast slip along x: the Coulomb cap mu K delta = 5 N, opposing the slip.
    let f = contact_force::<f64, true>(&c, DVec3::new(3.0, 0.0, 0.0), &p, 0.0);
    assert!(
        (f.x + 5.0).abs() < 1e-12 && f.y == 0.0 && (f.z + 10.0).abs() < 1e-12,
        "{f:?}"
    );
    // Slow slip: the viscous branch gamma |v_T|.
    let f = contact_force::<f64, true>(&c, DVec3::new(1e-6, 0.0, 0.0), &p, 0.0);
    assert!((f.x + 1.0).abs() < 1e-9, "{f:?}");
    // Without friction compiled in, no tangential force at all.
    let f = contact_force::<f64, false>(&c, DVec3::new(3.0, 0.0, 0.0), &p, 0.0);
    assert_eq!(f.x, 0.0);
}

#[test]
fn hash_is_linear_and_clamped() {
    let g = GridParams::<f64> {
        origin: DVec3::ZERO,
        cell_size: 1.0,
        inv_cell_size: 1.0,
        dims: [4, 3, 2],
        _pad: 0,
    };
    // Cell (2, 1, 1) of a 4 x 3 grid: key = x + nx (y + ny z).
    let (x, y, z) = (2, 1, 1);
    assert_eq!(
        hash_position(DVec3::new(2.5, 1.5, 1.5), &g),
        x + 4 * (y + 3 * z)
    );
    assert_eq!(cell_coords(DVec3::new(-7.0, 99.0, 0.5), &g), [0, 2, 0]);
    assert_eq!(cell_coords(DVec3::new(f64::NAN, 0.0, 0.0), &g), [0, 0, 0]);
}

#[test]
fn range_marks_cover_each_cell_once() {
    let keys = [1u32, 1, 4, 4, 4, 7];
    let (mut start, mut end) = ([u32::MAX; 8], [0u32; 8]);
    for i in 0..keys.len() {
        let m = range_marks(i, &keys);
        if let Some(k) = m.starts {
            start[k as usize] = i as u32;
        }
        if let Some(k) = m.ends_prev {
            end[k as usize] = i as u32;
        }
        if let Some(k) = m.ends_last {
            end[k as usize] = keys.len() as u32;
        }
    }
    assert_eq!((start[1], end[1]), (0, 2));
    assert_eq!((start[4], end[4]), (2, 5));
    assert_eq!((start[7], end[7]), (5, 6));
    assert_eq!(start[0], u32::MAX);
}
