//! Constraint values and sparse Jacobians: finite differences per family at
//! configurations far from the sources, structure checks, and errors.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rod::{OverlapKind, RodError, System};
use std::collections::HashSet;

const TOL: f64 = 1e-6;

fn values(sys: &System, x: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; sys.n_constraints()];
    sys.constraint_values(x, &mut c).unwrap();
    c
}

fn dense_jacobian(sys: &System, x: &[f64]) -> Vec<f64> {
    let (rows, cols) = sys.jacobian_structure();
    let mut v = vec![0.0; rows.len()];
    sys.jacobian_values(x, &mut v).unwrap();
    let n = sys.n_vars();
    let mut j = vec![0.0; sys.n_constraints() * n];
    for k in 0..rows.len() {
        j[rows[k] * n + cols[k]] += v[k];
    }
    j
}

fn assert_structure_sane(sys: &System) {
    let (rows, cols) = sys.jacobian_structure();
    assert_eq!(rows.len(), cols.len());
    assert_eq!(rows.len(), sys.jacobian_nnz());
    let mut seen = HashSet::new();
    for (&r, &c) in rows.iter().zip(&cols) {
        assert!(r < sys.n_constraints() && c < sys.n_vars());
        assert!(seen.insert((r, c)), "duplicate Jacobian entry ({r}, {c})");
    }
}

fn check_family(sys: &System, x: &[f64], name: &str) {
    assert_structure_sane(sys);
    let j = dense_jacobian(sys, x);
    let r = fd_check_jacobian(|y| values(sys, y), x, &j, sys.n_constraints());
    assert!(
        r.rel_err <= TOL,
        "{name} Jacobian: relative error {:e} at h = {:e}",
        r.rel_err,
        r.step
    );
}

#[test]
fn edge_length_jacobian_matches_finite_differences() {
    for seed in [1, 2] {
        let (mut sys, x) = two_rods(seed);
        assert_eq!(sys.add_edge_lengths(0, 0..10).unwrap(), 0..10);
        assert_eq!(sys.add_edge_lengths(1, 2..6).unwrap(), 10..14);
        assert_eq!(sys.n_constraints(), 14);
        check_family(&sys, &x, "edge length");
    }
}

#[test]
fn plane_jacobian_matches_finite_differences() {
    let (mut sys, x) = two_rods(3);
    assert_eq!(sys.add_plane(0, 0, 1, [0.3, -1.0, 2.0]).unwrap(), 0);
    assert_eq!(sys.add_plane(1, 8, 7, [1.0, 0.0, 0.0]).unwrap(), 1);
    check_family(&sys, &x, "plane");
}

fn overlap_pairs() -> Vec<((usize, usize), (usize, usize))> {
    vec![
        ((0, 3), (1, 4)),  // interior
        ((0, 10), (1, 0)), // over the last vertex: m₂ of the last edge
        ((1, 0), (0, 2)),  // over the first vertex
        ((0, 5), (0, 6)),  // same rod, under vertex on the over edge
        ((0, 5), (0, 5 + 3)),
    ]
}

fn check_overlap(kind: OverlapKind, rows_each: usize) {
    for seed in [4, 5] {
        let (mut sys, x) = two_rods(seed);
        for (k, (o, u)) in overlap_pairs().into_iter().enumerate() {
            let r = sys.add_overlap(kind, o, u, 0.1 + 0.05 * k as f64).unwrap();
            assert_eq!(r, k * rows_each..(k + 1) * rows_each);
        }
        check_family(&sys, &x, &format!("{kind:?}"));
    }
}

#[test]
fn stacked_overlap_jacobian_matches_finite_differences() {
    check_overlap(OverlapKind::Stacked, 3);
}

#[test]
fn vertical_overlap_jacobian_matches_finite_differences() {
    check_overlap(OverlapKind::Vertical, 3);
}

#[test]
fn proximity_overlap_jacobian_matches_finite_differences() {
    check_overlap(OverlapKind::Proximity, 1);
}

#[test]
fn check_fails_for_a_frozen_frame_stacked_jacobian() {
    // Treating m₂ as a constant (only the ±identity blocks) must be caught.
    let (mut sys, x) = two_rods(6);
    sys.add_overlap(OverlapKind::Stacked, (0, 3), (1, 4), 0.2)
        .unwrap();
    let n = sys.n_vars();
    let mut wrong = vec![0.0; 3 * n];
    for k in 0..3 {
        wrong[k * n + sys.position_index(0, 3) + k] = 1.0;
        wrong[k * n + sys.position_index(1, 4) + k] = -1.0;
    }
    let r = fd_check_jacobian(|y| values(&sys, y), &x, &wrong, 3);
    assert!(
        r.rel_err > 1e-2,
        "frozen-frame Jacobian went unnoticed: {:e}",
        r.rel_err
    );
    // And a single flipped sign in the true one.
    let mut j = dense_jacobian(&sys, &x);
    let th = sys.theta_index(0, 3);
    j[th] *= -1.0;
    assert!(j[th] != 0.0);
    let r = fd_check_jacobian(|y| values(&sys, y), &x, &j, 3);
    assert!(
        r.rel_err > 1e-3,
        "sign flip went unnoticed: {:e}",
        r.rel_err
    );
}

#[test]
fn mixed_constraints_keep_their_row_order_and_structure() {
    let (mut sys, x) = two_rods(7);
    let a = sys.add_edge_lengths(0, 1..9).unwrap();
    let p = sys.add_plane(0, 0, 1, [0.0, 1.0, 0.0]).unwrap();
    let s = sys
        .add_overlap(OverlapKind::Stacked, (0, 4), (1, 4), 0.2)
        .unwrap();
    let q = sys
        .add_overlap(OverlapKind::Proximity, (1, 2), (0, 7), 0.2)
        .unwrap();
    assert_eq!((a, p, s, q), (0..8, 8, 9..12, 12..13));
    let before = sys.jacobian_structure();
    check_family(&sys, &x, "mixed");
    assert_eq!(sys.jacobian_structure(), before, "structure changed with x");
    sys.clear_constraints();
    assert_eq!(sys.n_constraints(), 0);
    assert_eq!(sys.jacobian_structure(), (vec![], vec![]));
}

#[test]
fn constraint_values_are_the_documented_residuals() {
    let (mut sys, x) = two_rods(8);
    sys.add_edge_lengths(1, 3..4).unwrap();
    sys.add_plane(1, 2, 5, [0.0, 0.0, 2.0]).unwrap();
    sys.add_overlap(OverlapKind::Vertical, (0, 2), (1, 6), 0.3)
        .unwrap();
    sys.add_overlap(OverlapKind::Proximity, (0, 2), (1, 6), 0.3)
        .unwrap();
    sys.add_overlap(OverlapKind::Stacked, (0, 10), (1, 6), 0.3)
        .unwrap();
    let p = |r: usize, v: usize| V3::from_column_slice(&x[sys.position_index(r, v)..][..3]);
    let c = values(&sys, &x);
    let v = p(0, 2) - p(1, 6);
    assert!((c[1] - (p(1, 5) - p(1, 2)).z).abs() < 1e-14);
    assert!((c[2] - v.x).abs() < 1e-14 && (c[3] - v.y).abs() < 1e-14);
    assert!((c[4] - (v.z - 0.3)).abs() < 1e-14);
    assert!((c[5] - (v.norm_squared() - 0.09)).abs() < 1e-14);
    let f = sys.frames(&x, 0).unwrap();
    let m2 = V3::from_column_slice(&f.m2[9]); // vertex n = 10 → last edge 9
    let w = p(0, 10) - p(1, 6) - m2 * 0.3;
    for k in 0..3 {
        assert!((c[6 + k] - w[k]).abs() < 1e-14);
    }
    // Edge length row vanishes where the edge has its rest length.
    let mut s2 = System::new();
    let mut rng = rng(9);
    let mut spec = random_rod(&mut rng, 4, 0.3, 0.3, 1.0, stiff(1.0, 1.0, 1.0, 0.0));
    spec.rest_lengths = (0..4)
        .map(|j| {
            (V3::from_column_slice(&spec.positions[j + 1])
                - V3::from_column_slice(&spec.positions[j]))
            .norm()
        })
        .collect();
    s2.add_rod(spec).unwrap();
    s2.add_edge_lengths(0, 0..4).unwrap();
    let c2 = values(&s2, &s2.initial_x());
    assert!(c2.iter().all(|v| v.abs() < 1e-14), "{c2:?}");
}

#[test]
fn constraint_errors_are_values() {
    let (mut sys, x) = two_rods(10);
    let e = sys.add_edge_lengths(2, 0..1).unwrap_err();
    assert_eq!(e, RodError::RodOutOfRange { rod: 2, n_rods: 2 });
    assert!(e.to_string().contains("rod index 2"));
    let e = sys.add_edge_lengths(0, 5..11).unwrap_err();
    assert!(e.to_string().contains("5..11"), "{e}");
    let e = sys.add_plane(0, 0, 11, [1.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("vertex 11"), "{e}");
    let e = sys.add_plane(0, 1, 1, [1.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("two different vertices"), "{e}");
    let e = sys.add_plane(0, 0, 1, [0.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("normal"), "{e}");
    let e = sys.add_plane(0, 0, 1, [f64::NAN, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("normal"), "{e}");
    for d in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let e = sys
            .add_overlap(OverlapKind::Stacked, (0, 1), (1, 1), d)
            .unwrap_err();
        assert!(e.to_string().contains("offset"), "{e}");
    }
    let e = sys
        .add_overlap(OverlapKind::Proximity, (1, 3), (1, 3), 0.2)
        .unwrap_err();
    assert!(e.to_string().contains("with itself"), "{e}");
    let e = sys
        .add_overlap(OverlapKind::Vertical, (1, 9), (0, 3), 0.2)
        .unwrap_err();
    assert!(e.to_string().contains("vertex 9"), "{e}");
    assert_eq!(
        sys.n_constraints(),
        0,
        "a failed add must not leave rows behind"
    );
    // Wrong buffer sizes and bad x.
    sys.add_edge_lengths(0, 0..2).unwrap();
    let mut out = vec![0.0; 3];
    assert!(matches!(
        sys.constraint_values(&x, &mut out),
        Err(RodError::WrongVectorLength { .. })
    ));
    let mut y = x.clone();
    y[7] = f64::NAN;
    let mut out = vec![0.0; 2];
    let e = sys.constraint_values(&y, &mut out).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    let mut jv = vec![0.0; sys.jacobian_nnz()];
    assert!(sys.jacobian_values(&y, &mut jv).is_err());
}

#[test]
fn stacked_overlap_errors_on_reversed_tangent() {
    let (mut sys, _) = two_rods(11);
    sys.add_overlap(OverlapKind::Stacked, (0, 3), (1, 4), 0.2)
        .unwrap();
    let mut x = sys.initial_x();
    // Reverse edge 3 of rod 0 by swapping its end points.
    let a = sys.position_index(0, 3);
    let b = sys.position_index(0, 4);
    let d: Vec<f64> = (0..3).map(|k| x[b + k] - x[a + k]).collect();
    for k in 0..3 {
        x[b + k] = x[a + k] - d[k];
    }
    let mut out = vec![0.0; 3];
    let e = sys.constraint_values(&x, &mut out).unwrap_err();
    assert!(e.to_string().contains("re-anchor"), "{e}");
}
