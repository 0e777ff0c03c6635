//! Couplings between points inside edges: values, Jacobians (against central
//! differences of the values) and Hessians (against central differences of
//! Jᵀλ), far from the frames' sources.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rand::Rng;
use rod::{OverlapKind, RodPoint, System};

fn points() -> Vec<(RodPoint, RodPoint)> {
    vec![
        ((0, 3, 0.37), (1, 4, 0.81)),
        ((0, 9, 0.5), (1, 0, 0.2)),  // the last edges
        ((0, 5, 0.25), (0, 6, 0.6)), // one rod, sharing vertex 6
        ((1, 2, 0.0), (0, 7, 1.0)),  // vertices written as points
    ]
}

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

fn jt_lambda(sys: &System, x: &[f64], lambda: &[f64]) -> Vec<f64> {
    let n = sys.n_vars();
    let j = dense_jacobian(sys, x);
    (0..n)
        .map(|c| {
            (0..sys.n_constraints())
                .map(|r| j[r * n + c] * lambda[r])
                .sum()
        })
        .collect()
}

fn dense_hessian(sys: &System, x: &[f64], lambda: &[f64]) -> Vec<f64> {
    let (rows, cols) = sys.hessian_structure();
    let mut v = vec![0.0; rows.len()];
    sys.hessian_values(x, 0.0, lambda, &mut v).unwrap();
    let n = sys.n_vars();
    let mut h = vec![0.0; n * n];
    for k in 0..rows.len() {
        h[rows[k] * n + cols[k]] += v[k];
        if rows[k] != cols[k] {
            h[cols[k] * n + rows[k]] += v[k];
        }
    }
    h
}

fn check(kind: OverlapKind) {
    for seed in [11, 12] {
        let (mut sys, x) = two_rods(seed);
        for (k, (o, u)) in points().into_iter().enumerate() {
            sys.add_overlap_at(kind, o, u, 0.1 + 0.05 * k as f64)
                .unwrap();
        }
        let m = sys.n_constraints();
        let j = dense_jacobian(&sys, &x);
        let r = fd_check_jacobian(|y| values(&sys, y), &x, &j, m);
        assert!(r.rel_err <= 1e-6, "{kind:?} Jacobian: {:e}", r.rel_err);
        let mut rng = rng(seed + 50);
        let lambda: Vec<f64> = (0..m).map(|_| rng.gen_range(-3.0..3.0)).collect();
        let h = dense_hessian(&sys, &x, &lambda);
        if kind == OverlapKind::Vertical {
            assert!(h.iter().all(|v| *v == 0.0));
            continue;
        }
        let r = fd_check_jacobian(|y| jt_lambda(&sys, y, &lambda), &x, &h, sys.n_vars());
        assert!(r.rel_err <= 1e-6, "{kind:?} Hessian: {:e}", r.rel_err);
    }
}

#[test]
fn stacked_points_match_finite_differences() {
    check(OverlapKind::Stacked);
}

#[test]
fn vertical_points_match_finite_differences() {
    check(OverlapKind::Vertical);
}

#[test]
fn proximity_points_match_finite_differences() {
    check(OverlapKind::Proximity);
}

#[test]
fn a_point_lies_on_the_cubic_through_the_four_vertices_around_it() {
    let (mut sys, x) = two_rods(13);
    sys.add_overlap_at(OverlapKind::Vertical, (0, 3, 0.25), (1, 4, 0.5), 0.2)
        .unwrap();
    let p = |r: usize, v: usize| {
        let i = sys.position_index(r, v);
        [x[i], x[i + 1], x[i + 2]]
    };
    let c = values(&sys, &x);
    // Lagrange weights of the nodes −1, 0, 1, 2 at s = 1/4 and at s = 1/2.
    let quarter = [-0.0546875, 0.8203125, 0.2734375, -0.0390625];
    let half = [-0.0625, 0.5625, 0.5625, -0.0625];
    for k in 0..3 {
        let over: f64 = (0..4).map(|i| quarter[i] * p(0, 2 + i)[k]).sum();
        let under: f64 = (0..4).map(|i| half[i] * p(1, 3 + i)[k]).sum();
        let want = over - under - if k == 2 { 0.2 } else { 0.0 };
        assert!((c[k] - want).abs() < 1e-14);
    }
    // the same as the vertex form at s = 0
    let mut a = System::new();
    let mut b = System::new();
    let (s0, _) = two_rods(13);
    for sys in [&mut a, &mut b] {
        *sys = s0.clone();
    }
    a.add_overlap(OverlapKind::Stacked, (0, 10), (1, 3), 0.2)
        .unwrap();
    b.add_overlap_at(OverlapKind::Stacked, (0, 9, 1.0), (1, 3, 0.0), 0.2)
        .unwrap();
    assert_eq!(values(&a, &x), values(&b, &x));
    assert_eq!(a.jacobian_structure(), b.jacobian_structure());
}

#[test]
fn bad_points_are_errors() {
    let (mut sys, _) = two_rods(14);
    for (o, u) in [
        ((0, 10, 0.5), (1, 2, 0.5)), // edge out of range
        ((0, 2, 1.5), (1, 2, 0.5)),  // s > 1
        ((0, 2, f64::NAN), (1, 2, 0.5)),
        ((0, 2, 1.0), (0, 3, 0.0)), // the same vertex
        ((3, 2, 0.5), (1, 2, 0.5)), // no such rod
    ] {
        assert!(
            sys.add_overlap_at(OverlapKind::Stacked, o, u, 0.2).is_err(),
            "{o:?} {u:?}"
        );
    }
    assert_eq!(sys.n_constraints(), 0);
}

/// The stacked coupling's normal: the over rod's m₂ at the point. On a straight
/// strip twisting uniformly (θ = τσ), the blend of the two bracketing edges' m₂
/// is second order in the edge length; an edge's own m₂ held along the edge
/// would be first order (error ½τh at its ends) and fail the ratio.
#[test]
fn the_stacked_normal_at_a_point_is_second_order_along_a_twisting_strip() {
    let (tau, length, d) = (1.3, 2.0, 0.2);
    let error = |n: usize, at: f64| {
        let h = length / n as f64;
        let spec = rod::RodSpec {
            positions: (0..=n).map(|i| [i as f64 * h, 0.0, 0.0]).collect(),
            theta: (0..n).map(|i| tau * (i as f64 + 0.5) * h).collect(),
            directors: vec![[0.0, 1.0, 0.0]; n],
            rest_lengths: vec![h; n],
            stiffness: stiff(1.0, 1.0, 1.0, 0.0),
            rest_curvature: None,
            rest_twist: None,
            vertex_loads: None,
            reference_twist: None,
        };
        let mut sys = System::new();
        sys.add_rod(spec.clone()).unwrap();
        let mut under = spec;
        for p in &mut under.positions {
            p[2] = -d;
        }
        sys.add_rod(under).unwrap();
        let sigma = at * length / h;
        let (edge, s) = (sigma.floor() as usize, sigma.fract());
        sys.add_overlap_at(OverlapKind::Stacked, (0, edge, s), (1, edge, s), d)
            .unwrap();
        let x = sys.initial_x();
        let c = values(&sys, &x);
        // v = d ẑ; the row is v − d m̂, so m̂ = ẑ − c/d.
        let m = [-c[0] / d, -c[1] / d, 1.0 - c[2] / d];
        let th = tau * at * length;
        // m₂ = d₂ cos θ − d₁ sin θ with d₁ = ŷ, d₂ = x̂ × ŷ = ẑ.
        let want = [0.0, -th.sin(), th.cos()];
        (0..3).map(|k| (m[k] - want[k]).powi(2)).sum::<f64>().sqrt()
    };
    for at in [0.33, 0.57, 0.81] {
        let (coarse, fine) = (error(10, at), error(20, at));
        assert!(coarse > 1e-6, "the check would be vacuous at {at}");
        assert!(coarse / fine > 3.5, "at {at}: {coarse:e} → {fine:e}");
    }
}
