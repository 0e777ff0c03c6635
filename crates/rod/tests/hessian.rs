//! The exact Lagrangian Hessian against central differences of the analytic
//! gradient (energy) and of Jᵀλ (constraints), per energy term and per
//! constraint family, at configurations whose tangents turned 85–150° from
//! their frames' sources; and proof that the check catches a dropped term.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rand::Rng;
use rod::{ClampEnd, OverlapKind, RodSpec, Stiffness, System};
use std::collections::HashSet;

const TOL: f64 = 1e-6;

/// Two rods (12 and 9 edges) with stiffness `s`, rest curvatures and twists
/// and loads, at a random point far from their sources.
fn setup(s: Stiffness, seed: u64) -> (System, Vec<f64>) {
    let mut rng = rng(seed);
    let mut sys = System::new();
    for n in [12, 9] {
        let mut spec: RodSpec = random_rod(&mut rng, n, 0.25, 0.5, 3.0, s);
        random_rest_state(&mut spec, &mut rng, 10.0);
        sys.add_rod(spec).unwrap();
    }
    let x0 = sys.initial_x();
    let x = perturb(&sys, &x0, &mut rng, 100.0, 2.0);
    let angle = sys.max_source_angle(&x).to_degrees();
    assert!(angle > 85.0 && angle < 150.0, "turned {angle}°");
    (sys, x)
}

/// Dense symmetric Hessian of σE + λᵀg from the sparse lower triangle.
fn dense_hessian(sys: &System, x: &[f64], sigma: f64, lambda: &[f64]) -> Vec<f64> {
    let (rows, cols) = sys.hessian_structure();
    let mut v = vec![0.0; rows.len()];
    sys.hessian_values(x, sigma, lambda, &mut v).unwrap();
    let n = sys.n_vars();
    let mut h = vec![0.0; n * n];
    for k in 0..rows.len() {
        assert!(
            rows[k] >= cols[k],
            "entry ({}, {}) above the diagonal",
            rows[k],
            cols[k]
        );
        h[rows[k] * n + cols[k]] += v[k];
        if rows[k] != cols[k] {
            h[cols[k] * n + rows[k]] += v[k];
        }
    }
    h
}

/// ∇(σE + λᵀg) = σ∇E + Jᵀλ.
fn lagrangian_gradient(sys: &System, x: &[f64], sigma: f64, lambda: &[f64]) -> Vec<f64> {
    let n = sys.n_vars();
    let mut g = vec![0.0; n];
    sys.energy_gradient(x, &mut g).unwrap();
    for v in &mut g {
        *v *= sigma;
    }
    let (rows, cols) = sys.jacobian_structure();
    let mut jv = vec![0.0; rows.len()];
    sys.jacobian_values(x, &mut jv).unwrap();
    for k in 0..rows.len() {
        g[cols[k]] += jv[k] * lambda[rows[k]];
    }
    g
}

fn assert_structure_sane(sys: &System) {
    let (rows, cols) = sys.hessian_structure();
    assert_eq!(rows.len(), sys.hessian_nnz());
    let mut seen = HashSet::new();
    for (&r, &c) in rows.iter().zip(&cols) {
        assert!(r < sys.n_vars() && c <= r);
        assert!(seen.insert((r, c)), "duplicate Hessian entry ({r}, {c})");
    }
}

/// Best relative (Frobenius) error of `h` against central differences of the
/// Lagrangian gradient.
fn fd_error(sys: &System, x: &[f64], sigma: f64, lambda: &[f64], h: &[f64]) -> f64 {
    hessian_fd_error(|y| lagrangian_gradient(sys, y, sigma, lambda), x, h)
}

fn check_energy(s: Stiffness, name: &str) {
    for seed in [1, 2, 3] {
        let (sys, x) = setup(s, seed);
        assert_structure_sane(&sys);
        let sigma = 0.7;
        let h = dense_hessian(&sys, &x, sigma, &[]);
        let e = fd_error(&sys, &x, sigma, &[], &h);
        eprintln!("{name} seed {seed}: rel err {e:.2e}");
        assert!(
            e <= TOL,
            "{name} Hessian, seed {seed}: relative error {e:e}"
        );
    }
}

#[test]
fn bend_hessian_matches_differences_of_the_gradient() {
    check_energy(stiff(3.0, 0.5, 0.0, 0.0), "bend");
}

#[test]
fn anisotropic_bend_hessian_matches_differences_of_the_gradient() {
    check_energy(stiff(256.0, 1.0, 0.0, 0.0), "bend, B11/B22 = 256");
}

#[test]
fn anisotropic_bend_with_twist_hessian_matches_differences_of_the_gradient() {
    // the bending's vertex frame turns with the twist: bend–twist cross terms
    check_energy(stiff(256.0, 1.0, 0.8, 0.0), "bend + twist, B11/B22 = 256");
}

#[test]
fn twist_hessian_matches_differences_of_the_gradient() {
    check_energy(stiff(0.0, 0.0, 0.8, 0.0), "twist");
}

#[test]
fn stretch_hessian_matches_differences_of_the_gradient() {
    check_energy(stiff(0.0, 0.0, 0.0, 50.0), "stretch");
}

#[test]
fn total_hessian_matches_differences_of_the_gradient() {
    check_energy(stiff(3.0, 0.5, 0.8, 50.0), "total");
}

#[test]
fn loads_have_no_hessian() {
    // The load is linear: its gradient does not change, and it adds nothing.
    let (sys, x) = setup(stiff(0.0, 0.0, 0.0, 0.0), 4);
    let h = dense_hessian(&sys, &x, 1.0, &[]);
    assert!(h.iter().all(|v| *v == 0.0));
    let g0 = lagrangian_gradient(&sys, &x, 1.0, &[]);
    let y: Vec<f64> = x.iter().map(|v| v + 0.3).collect();
    assert_eq!(g0, lagrangian_gradient(&sys, &y, 1.0, &[]));
    assert!(g0.iter().any(|v| *v != 0.0));
}

fn random_lambda(sys: &System, seed: u64) -> Vec<f64> {
    let mut rng = rng(seed);
    (0..sys.n_constraints())
        .map(|_| rng.gen_range(-5.0..5.0))
        .collect()
}

fn check_constraints(add: impl Fn(&mut System), name: &str, linear: bool) {
    for seed in [5, 6] {
        let (mut sys, x) = setup(stiff(1.0, 1.0, 1.0, 0.0), seed);
        add(&mut sys);
        assert_structure_sane(&sys);
        let lambda = random_lambda(&sys, seed + 100);
        let h = dense_hessian(&sys, &x, 0.0, &lambda);
        if linear {
            assert!(h.iter().all(|v| *v == 0.0), "{name} is linear");
            continue;
        }
        let e = fd_error(&sys, &x, 0.0, &lambda, &h);
        eprintln!("{name} seed {seed}: rel err {e:.2e}");
        assert!(
            e <= TOL,
            "{name} Hessian, seed {seed}: relative error {e:e}"
        );
    }
}

fn overlap_pairs() -> Vec<((usize, usize), (usize, usize))> {
    vec![
        ((0, 3), (1, 4)),  // interior
        ((0, 12), (1, 0)), // over the last vertex: m₂ of the last edge
        ((1, 0), (0, 2)),  // over the first vertex
        ((0, 5), (0, 6)),  // same rod, under vertex on the over edge
    ]
}

fn overlaps(kind: OverlapKind) -> impl Fn(&mut System) {
    move |sys: &mut System| {
        for (k, (o, u)) in overlap_pairs().into_iter().enumerate() {
            sys.add_overlap(kind, o, u, 0.1 + 0.05 * k as f64).unwrap();
        }
    }
}

#[test]
fn edge_length_hessian_matches_differences_of_the_jacobian() {
    check_constraints(
        |s| {
            s.add_edge_lengths(0, 0..12).unwrap();
            s.add_edge_lengths(1, 2..7).unwrap();
        },
        "edge length",
        false,
    );
}

#[test]
fn plane_rows_are_linear() {
    check_constraints(
        |s| {
            s.add_plane(0, 0, 1, [0.3, -1.0, 2.0]).unwrap();
            s.add_plane(1, 9, 8, [1.0, 0.0, 0.0]).unwrap();
        },
        "plane",
        true,
    );
}

#[test]
fn stacked_overlap_hessian_matches_differences_of_the_jacobian() {
    check_constraints(overlaps(OverlapKind::Stacked), "stacked", false);
}

#[test]
fn vertical_overlap_rows_are_linear() {
    check_constraints(overlaps(OverlapKind::Vertical), "vertical", true);
}

#[test]
fn proximity_overlap_hessian_matches_differences_of_the_jacobian() {
    check_constraints(overlaps(OverlapKind::Proximity), "proximity", false);
}

#[test]
fn everything_together_matches_and_the_structure_survives_clearing() {
    let (mut sys, x) = setup(stiff(3.0, 0.5, 0.8, 50.0), 8);
    let energy_only = sys.hessian_nnz();
    sys.add_edge_lengths(0, 0..12).unwrap();
    overlaps(OverlapKind::Stacked)(&mut sys);
    overlaps(OverlapKind::Proximity)(&mut sys);
    let lambda = random_lambda(&sys, 9);
    let h = dense_hessian(&sys, &x, 1.3, &lambda);
    assert!(fd_error(&sys, &x, 1.3, &lambda, &h) <= TOL);
    sys.clear_constraints();
    assert_eq!(sys.hessian_nnz(), energy_only);
    let h = dense_hessian(&sys, &x, 1.0, &[]);
    assert!(fd_error(&sys, &x, 1.0, &[], &h) <= TOL);
}

#[test]
fn the_check_catches_a_dropped_transport_term() {
    // The same Hessian with the sources moved to the current tangents drops
    // exactly the second derivatives of the finite transport (and of the
    // reference twist through it), which vanish only at the source.
    for s in [stiff(3.0, 0.5, 0.0, 0.0), stiff(0.0, 0.0, 0.8, 0.0)] {
        let (sys, x) = setup(s, 1);
        let mut at_source = sys.clone();
        at_source.reanchor(&x).unwrap();
        let wrong = dense_hessian(&at_source, &x, 1.0, &[]);
        let e = fd_error(&sys, &x, 1.0, &[], &wrong);
        assert!(e > 1e-2, "a frozen-transport Hessian went unnoticed: {e:e}");
    }
}

#[test]
fn the_check_catches_a_dropped_constraint_term() {
    // Stacked rows without m₂'s second derivatives (multipliers left out of
    // the Hessian but not of the gradient).
    let (mut sys, x) = setup(stiff(1.0, 1.0, 1.0, 0.0), 5);
    sys.add_edge_lengths(0, 0..12).unwrap();
    let rows = sys
        .add_overlap(OverlapKind::Stacked, (0, 3), (1, 4), 0.2)
        .unwrap();
    let lambda = random_lambda(&sys, 3);
    let mut partial = lambda.clone();
    for r in rows {
        partial[r] = 0.0;
    }
    let wrong = dense_hessian(&sys, &x, 1.0, &partial);
    let e = fd_error(&sys, &x, 1.0, &lambda, &wrong);
    assert!(e > 1e-3, "a dropped stacked term went unnoticed: {e:e}");
    // and one flipped entry of the right one
    let mut h = dense_hessian(&sys, &x, 1.0, &lambda);
    let (i, j) = (sys.theta_index(0, 3), sys.position_index(0, 4));
    assert!(h[i * x.len() + j] != 0.0);
    h[i * x.len() + j] *= -1.0;
    h[j * x.len() + i] *= -1.0;
    assert!(fd_error(&sys, &x, 1.0, &lambda, &h) > 1e-4);
}

#[test]
fn hessian_errors_are_values() {
    let (mut sys, x) = setup(stiff(1.0, 1.0, 1.0, 0.0), 2);
    sys.add_edge_lengths(0, 0..3).unwrap();
    let nnz = sys.hessian_nnz();
    let mut out = vec![0.0; nnz];
    assert!(sys.hessian_values(&x, 1.0, &[0.0; 2], &mut out).is_err());
    assert!(sys
        .hessian_values(&x, 1.0, &[0.0; 3], &mut out[1..])
        .is_err());
    assert!(sys
        .hessian_values(&x[1..], 1.0, &[0.0; 3], &mut out)
        .is_err());
    let mut bad = x.clone();
    bad[4] = f64::NAN;
    assert!(sys.hessian_values(&bad, 1.0, &[0.0; 3], &mut out).is_err());
    let mut folded = x.clone();
    // vertex 2 onto vertex 1: a zero-length edge
    for c in 0..3 {
        folded[6 + c] = folded[3 + c];
    }
    assert!(sys
        .hessian_values(&folded, 1.0, &[0.0; 3], &mut out)
        .is_err());
}

/// The pattern is extended in place (a rod, a clamp, constraint rows) and its
/// constraint entries are cut off on `clear_constraints`: after any sequence of
/// edits the dense Hessian equals that of a system built in one go, also when a
/// clamp was added after the rows (then clearing rebuilds), and a replaced
/// clamp keeps the pattern.
#[test]
fn hessian_after_pattern_edits_equals_a_fresh_build() {
    let s = stiff(2.0, 0.5, 1.5, 0.0);
    let rows = |sys: &mut System| {
        sys.add_edge_lengths(0, 0..12).unwrap();
        sys.add_overlap(OverlapKind::Stacked, (0, 3), (1, 4), 0.2)
            .unwrap();
        sys.add_overlap(OverlapKind::Proximity, (0, 8), (1, 2), 0.3)
            .unwrap();
    };
    let clamp = |sys: &mut System, angle: f64| {
        sys.add_clamp(0, ClampEnd::End, [1.0, 0.2, 0.1], [0.0, 0.0, 1.0], angle)
            .unwrap();
    };
    for clamp_last in [false, true] {
        let (mut fresh, x) = setup(s, 9);
        let (mut edited, _) = setup(s, 9);
        clamp(&mut fresh, 0.4);
        rows(&mut fresh);
        // Cleared while empty, rows, cleared, a clamp (before or after the rows),
        // replaced, rows again.
        edited.clear_constraints();
        edited.clear_clamps();
        rows(&mut edited);
        edited.add_plane(1, 0, 1, [0.0, 1.0, 0.0]).unwrap();
        edited.clear_constraints();
        if clamp_last {
            rows(&mut edited);
            clamp(&mut edited, 0.1);
            let nnz = edited.hessian_nnz();
            clamp(&mut edited, 0.4);
            assert_eq!(
                edited.hessian_nnz(),
                nnz,
                "a replaced clamp grew the pattern"
            );
            edited.clear_constraints();
        } else {
            clamp(&mut edited, 0.4);
        }
        rows(&mut edited);
        assert_structure_sane(&edited);
        let lambda = random_lambda(&fresh, 3);
        let want = dense_hessian(&fresh, &x, 0.8, &lambda);
        let got = dense_hessian(&edited, &x, 0.8, &lambda);
        assert!(want.iter().any(|v| *v != 0.0));
        for (a, b) in want.iter().zip(&got) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "{a} vs {b}");
        }
        assert_eq!(fresh.hessian_nnz(), edited.hessian_nnz());
    }
}
