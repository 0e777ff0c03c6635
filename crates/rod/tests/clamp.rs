//! The second-order clamp term: its gradient against central differences of
//! its energy, its Hessian against central differences of its gradient, at
//! random configurations far from the frames' sources and the clamp frames,
//! and proof that the checks catch a dropped or flipped term.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rand::Rng;
use rod::{ClampEnd, RodError, Stiffness, System};

/// A rod of 10 edges (anisotropic section, twist), its two ends clamped to
/// random frames, at a random point far from its sources; and the same
/// system without the clamps.
fn setup(seed: u64) -> (System, System, Vec<f64>) {
    let mut rng = rng(seed);
    let s = Stiffness {
        b11: 25.6,
        b22: 0.1,
        beta: 0.3,
        stretch: 0.0,
    };
    let mut plain = System::new();
    let spec = random_rod(&mut rng, 10, 0.3, 0.4, 2.0, s);
    plain.add_rod(spec).unwrap();
    let x0 = plain.initial_x();
    let x = perturb(&plain, &x0, &mut rng, 100.0, 2.0);
    let mut clamped = plain.clone();
    let n = plain.n_edges(0);
    for (end, a, b) in [(ClampEnd::Start, 0, 1), (ClampEnd::End, n - 1, n)] {
        // A clamp tangent 20–60° from the edge's, a random director and angle.
        let pa = V3::from_column_slice(&x[3 * a..3 * a + 3]);
        let pb = V3::from_column_slice(&x[3 * b..3 * b + 3]);
        let t = (pb - pa).normalize();
        let d = rotate(&t.cross(&unit(&mut rng)), rng.gen_range(0.35..1.0), &t);
        let k = clamped
            .add_clamp(
                0,
                end,
                arr(&d),
                arr(&unit(&mut rng)),
                rng.gen_range(-3.0..3.0),
            )
            .unwrap();
        assert_eq!(k, if end == ClampEnd::Start { 0 } else { 1 });
    }
    (clamped, plain, x)
}

fn gradient(sys: &System, x: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; x.len()];
    sys.energy_gradient(x, &mut g).unwrap();
    g
}

fn clamp_gradient(sys: &System, x: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; x.len()];
    sys.clamp_gradient(x, &mut g).unwrap();
    g
}

/// Dense symmetric energy Hessian.
fn dense_hessian(sys: &System, x: &[f64]) -> Vec<f64> {
    let (rows, cols) = sys.hessian_structure();
    let mut v = vec![0.0; rows.len()];
    sys.hessian_values(x, 1.0, &[], &mut v).unwrap();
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

#[test]
fn clamp_gradient_matches_central_differences_of_its_energy() {
    for seed in [11, 12, 13] {
        let (sys, plain, x) = setup(seed);
        let clamp_energy =
            |y: &[f64]| sys.energy(y).unwrap().total - plain.energy(y).unwrap().total;
        let e = clamp_energy(&x);
        assert!(e > 1e-3, "clamp energy {e}: the check would be weak");
        let gc = clamp_gradient(&sys, &x);
        let r = fd_check(clamp_energy, &x, &gc);
        eprintln!("seed {seed}: clamp gradient rel err {:.2e}", r.rel_err);
        assert!(r.rel_err < 1e-7, "seed {seed}: {r:?}");
        // The system's gradient includes it.
        let g = gradient(&sys, &x);
        let r = fd_check(|y| sys.energy(y).unwrap().total, &x, &g);
        assert!(r.rel_err < 1e-7, "seed {seed}: total {r:?}");
        // A flipped clamp term fails the check.
        let flipped: Vec<f64> = g.iter().zip(&gc).map(|(a, b)| a - 2.0 * b).collect();
        let r = fd_check(|y| sys.energy(y).unwrap().total, &x, &flipped);
        assert!(
            r.rel_err > 1e-3,
            "seed {seed}: flipped clamp passed ({r:?})"
        );
    }
}

#[test]
fn clamp_hessian_matches_central_differences_of_the_gradient() {
    for seed in [21, 22, 23] {
        let (sys, plain, x) = setup(seed);
        let h = dense_hessian(&sys, &x);
        let e = hessian_fd_error(|y| gradient(&sys, y), &x, &h);
        eprintln!("seed {seed}: Hessian with clamps rel err {e:.2e}");
        assert!(e < 1e-6, "seed {seed}: {e:e}");
        // The clamps' share alone, against differences of the clamp gradient.
        let hp = dense_hessian(&plain, &x);
        let hc: Vec<f64> = h.iter().zip(&hp).map(|(a, b)| a - b).collect();
        let e = hessian_fd_error(|y| clamp_gradient(&sys, y), &x, &hc);
        eprintln!("seed {seed}: clamp Hessian rel err {e:.2e}");
        assert!(e < 1e-6, "seed {seed}: clamp {e:e}");
        // Dropping the clamps' Hessian, or flipping it, fails.
        let e = hessian_fd_error(|y| gradient(&sys, y), &x, &hp);
        assert!(
            e > 1e-3,
            "seed {seed}: dropped clamp Hessian passed ({e:e})"
        );
        let flipped: Vec<f64> = hp.iter().zip(&hc).map(|(a, b)| a - b).collect();
        let e = hessian_fd_error(|y| gradient(&sys, y), &x, &flipped);
        assert!(
            e > 1e-3,
            "seed {seed}: flipped clamp Hessian passed ({e:e})"
        );
    }
}

/// The clamp's Hessian entries fall inside the declared structure (none lost).
#[test]
fn clamp_entries_are_in_the_structure() {
    let (sys, _, x) = setup(31);
    let (rows, cols) = sys.hessian_structure();
    let mut v = vec![0.0; rows.len()];
    sys.hessian_values(&x, 1.0, &[], &mut v).unwrap();
    let n = sys.n_edges(0);
    let th0 = sys.theta_index(0, 0);
    let thn = sys.theta_index(0, n - 1);
    for (i, j) in [
        (th0, th0),
        (thn, thn),
        (th0, 0),
        (thn, sys.position_index(0, n)),
    ] {
        let (a, b) = if i >= j { (i, j) } else { (j, i) };
        assert!(rows.iter().zip(&cols).any(|(&r, &c)| r == a && c == b));
    }
}

/// A straight rod continuing its clamps' frames stores nothing; turning the
/// clamps' angle by a whole turn stores the whole turn's twist (turns are kept).
#[test]
fn straight_rod_in_line_with_its_clamps_is_at_rest() {
    let s = Stiffness {
        b11: 4.0,
        b22: 1.0,
        beta: 0.5,
        stretch: 0.0,
    };
    let n = 6;
    let mut sys = System::new();
    sys.add_rod(rod::RodSpec {
        positions: (0..=n).map(|i| [0.2 * i as f64, 0.0, 0.0]).collect(),
        theta: vec![0.4; n],
        directors: vec![[0.0, 1.0, 0.0]; n],
        rest_lengths: vec![0.2; n],
        stiffness: s,
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: None,
    })
    .unwrap();
    for end in [ClampEnd::Start, ClampEnd::End] {
        sys.add_clamp(0, end, [2.0, 0.0, 0.0], [0.0, 3.0, 0.0], 0.4)
            .unwrap();
    }
    let x = sys.initial_x();
    let e = sys.energy(&x).unwrap();
    assert!(e.total.abs() < 1e-14, "{e:?}");
    let g = gradient(&sys, &x);
    assert!(g.iter().all(|v| v.abs() < 1e-12));
    sys.add_clamp(
        0,
        ClampEnd::End,
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        0.4 + std::f64::consts::TAU,
    )
    .unwrap();
    assert_eq!(sys.n_clamps(), 2, "the same end is replaced, not added");
    let tw = sys.energy(&x).unwrap().twist;
    let expect = 0.5 * std::f64::consts::TAU.powi(2) / 0.2;
    assert!((tw - expect).abs() < 1e-9 * expect, "{tw} vs {expect}");
}

#[test]
fn bad_clamps_are_errors() {
    let (mut sys, _, _) = setup(41);
    for (t, d, a) in [
        ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.0),
        ([1.0, 0.0, 0.0], [2.0, 0.0, 0.0], 0.0),
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], f64::NAN),
        ([f64::INFINITY, 0.0, 0.0], [0.0, 1.0, 0.0], 0.0),
    ] {
        let err = sys.add_clamp(0, ClampEnd::Start, t, d, a).unwrap_err();
        assert!(
            matches!(err, RodError::InvalidClamp { rod: 0, .. }),
            "{err}"
        );
    }
    assert!(matches!(
        sys.add_clamp(3, ClampEnd::Start, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.0),
        Err(RodError::RodOutOfRange { .. })
    ));
    sys.clear_clamps();
    assert_eq!(sys.n_clamps(), 0);
}
