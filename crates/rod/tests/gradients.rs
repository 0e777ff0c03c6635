//! Finite-difference tests of the gradient of each energy term, at seeded
//! random configurations far from the source frames, and proof that the
//! check fails for a wrong gradient.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rand::Rng;
use rod::{EnergyTerms, RodSpec, Stiffness, System};

const TOL: f64 = 1e-6;

#[derive(Clone, Copy)]
enum Term {
    Bend,
    /// Bending with B11/B22 = 256 (a timber strip's w/t = 16), with torsion:
    /// the vertex frame's turn by m/2 weighs most there.
    StrongBend,
    Twist,
    Stretch,
    Load,
    All,
}

fn pick(t: Term, e: &EnergyTerms) -> f64 {
    match t {
        Term::Bend => e.bend,
        Term::Twist => e.twist,
        Term::Stretch => e.stretch,
        Term::Load => e.load,
        Term::All | Term::StrongBend => e.total,
    }
}

/// Two rods (12 and 9 edges) where only `term` is active, built at a random
/// curved configuration; returns the system and a point far from its sources.
fn setup(term: Term, seed: u64) -> (System, Vec<f64>) {
    let mut rng = rng(seed);
    let s = match term {
        Term::Bend => stiff(3.0, 0.5, 0.0, 0.0),
        Term::StrongBend => stiff(256.0, 1.0, 0.8, 0.0),
        Term::Twist => stiff(0.0, 0.0, 0.8, 0.0),
        Term::Stretch => stiff(0.0, 0.0, 0.0, 50.0),
        Term::Load => stiff(0.0, 0.0, 0.0, 0.0),
        Term::All => stiff(3.0, 0.5, 0.8, 50.0),
    };
    let mut sys = System::new();
    for n in [12, 9] {
        let mut spec: RodSpec = random_rod(&mut rng, n, 0.25, 0.5, 3.0, s);
        if matches!(term, Term::Bend | Term::StrongBend | Term::All) {
            spec.rest_curvature = Some(
                (0..n - 1)
                    .map(|_| std::array::from_fn(|_| rng.gen_range(-0.3..0.3)))
                    .collect(),
            );
        }
        if matches!(term, Term::Twist | Term::All) {
            spec.rest_twist = Some((0..n - 1).map(|_| rng.gen_range(-0.5..0.5)).collect());
        }
        if matches!(term, Term::Load | Term::All) {
            spec.vertex_loads = Some(
                (0..=n)
                    .map(|_| std::array::from_fn(|_| rng.gen_range(-10.0..10.0)))
                    .collect(),
            );
        }
        sys.add_rod(spec).unwrap();
    }
    let x0 = sys.initial_x();
    let x = perturb(&sys, &x0, &mut rng, 100.0, 2.0);
    (sys, x)
}

fn check_term(term: Term, seed: u64) -> FdReport {
    let (sys, x) = setup(term, seed);
    let angle = sys.max_source_angle(&x).to_degrees();
    assert!(
        angle > 85.0 && angle < 150.0,
        "tangents turned {angle}° from their sources"
    );
    let mut g = vec![0.0; sys.n_vars()];
    let e = sys.energy_gradient(&x, &mut g).unwrap();
    let e2 = sys.energy(&x).unwrap();
    assert_eq!(e, e2, "energy() and energy_gradient() disagree");
    assert!(pick(term, &e).abs() > 0.0);
    fd_check(|y| pick(term, &sys.energy(y).unwrap()), &x, &g)
}

fn assert_term(term: Term, name: &str) {
    for seed in [1, 2, 3] {
        let r = check_term(term, seed);
        eprintln!(
            "{name} seed {seed}: rel err {:.2e} at h = {:e}",
            r.rel_err, r.step
        );
        assert!(
            r.rel_err <= TOL,
            "{name} gradient, seed {seed}: relative error {:e} at h = {:e}",
            r.rel_err,
            r.step
        );
    }
}

#[test]
fn bend_gradient_matches_finite_differences() {
    assert_term(Term::Bend, "bend");
}

#[test]
fn strong_axis_bend_gradient_matches_finite_differences() {
    assert_term(Term::StrongBend, "bend + twist, B11/B22 = 256");
}

#[test]
fn twist_gradient_matches_finite_differences() {
    assert_term(Term::Twist, "twist");
}

#[test]
fn stretch_gradient_matches_finite_differences() {
    assert_term(Term::Stretch, "stretch");
}

#[test]
fn load_gradient_matches_finite_differences() {
    assert_term(Term::Load, "load");
}

#[test]
fn total_gradient_matches_finite_differences() {
    assert_term(Term::All, "total");
}

#[test]
fn per_term_energies_add_up_and_rod_energy_sums() {
    let (sys, x) = setup(Term::All, 7);
    let e = sys.energy(&x).unwrap();
    assert!(rel(e.total, e.bend + e.twist + e.stretch + e.load) < 1e-14);
    let sum: f64 = (0..sys.n_rods())
        .map(|r| sys.rod_energy(&x, r).unwrap().total)
        .sum();
    assert!(rel(sum, e.total) < 1e-12);
}

/// The gradient with the finite-transport terms removed: what the shortcut
/// ∂m_ref/∂x = ±κb/(2|e|) (exact only at the source) would give. The frame
/// rate coefficient of edge j is exactly dE/dθⱼ, and the transport adds
/// dE/dθⱼ · g_j to dE/deʲ with g = −(t̂ × t)/((1 + t̂·t)|e|).
fn without_finite_transport(sys: &System, x: &[f64], g: &[f64]) -> Vec<f64> {
    let mut w = g.to_vec();
    for r in 0..sys.n_rods() {
        let (st, _) = sys.sources(r);
        for (j, st) in st.iter().enumerate() {
            let pa = sys.position_index(r, j);
            let pb = sys.position_index(r, j + 1);
            let e = V3::from_column_slice(&x[pb..pb + 3]) - V3::from_column_slice(&x[pa..pa + 3]);
            let len = e.norm();
            let t = e / len;
            let s = V3::from_column_slice(st);
            let gt = -s.cross(&t) / ((1.0 + s.dot(&t)) * len);
            let c = g[sys.theta_index(r, j)];
            for k in 0..3 {
                w[pb + k] -= c * gt[k];
                w[pa + k] += c * gt[k];
            }
        }
    }
    w
}

#[test]
fn check_fails_without_finite_transport_terms() {
    for term in [Term::Twist, Term::Bend] {
        let (sys, x) = setup(term, 4);
        let mut g = vec![0.0; sys.n_vars()];
        sys.energy_gradient(&x, &mut g).unwrap();
        let f = |y: &[f64]| pick(term, &sys.energy(y).unwrap());
        assert!(fd_check(f, &x, &g).rel_err <= TOL);
        let wrong = without_finite_transport(&sys, &x, &g);
        let r = fd_check(f, &x, &wrong);
        assert!(
            r.rel_err > 1e-2,
            "dropping the finite-transport terms went unnoticed (rel err {:e})",
            r.rel_err
        );
    }
}

#[test]
fn finite_transport_terms_vanish_at_the_source() {
    // At the source the shortcut is exact, so removing the terms changes nothing.
    let (sys, _) = setup(Term::All, 5);
    let x = sys.initial_x();
    let mut g = vec![0.0; sys.n_vars()];
    sys.energy_gradient(&x, &mut g).unwrap();
    let w = without_finite_transport(&sys, &x, &g);
    let d: f64 = g
        .iter()
        .zip(&w)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-12 * g.iter().fold(0.0_f64, |m, v| m.max(v.abs())));
}

#[test]
fn check_fails_for_a_sign_flip_in_one_component() {
    let (sys, x) = setup(Term::All, 6);
    let mut g = vec![0.0; sys.n_vars()];
    sys.energy_gradient(&x, &mut g).unwrap();
    // Flip the largest θ-derivative of the second rod.
    let r = 1;
    let j = (0..sys.n_edges(r))
        .max_by(|&a, &b| {
            g[sys.theta_index(r, a)]
                .abs()
                .total_cmp(&g[sys.theta_index(r, b)].abs())
        })
        .unwrap();
    let mut wrong = g.clone();
    wrong[sys.theta_index(r, j)] *= -1.0;
    let rep = fd_check(|y| sys.energy(y).unwrap().total, &x, &wrong);
    assert!(
        rep.rel_err > 1e-3,
        "sign flip went unnoticed: {:e}",
        rep.rel_err
    );
}

#[test]
fn gradient_overwrites_the_buffer() {
    let (sys, x) = setup(Term::All, 8);
    let mut g1 = vec![0.0; sys.n_vars()];
    let mut g2 = vec![123.0; sys.n_vars()];
    sys.energy_gradient(&x, &mut g1).unwrap();
    sys.energy_gradient(&x, &mut g2).unwrap();
    assert_eq!(g1, g2);
}

#[test]
fn single_straight_rod_gradient_at_rest_is_zero() {
    let n = 5;
    let spec = RodSpec {
        positions: (0..=n).map(|i| [i as f64 * 0.2, 0.0, 0.0]).collect(),
        theta: vec![0.3; n],
        directors: vec![[0.0, 1.0, 0.0]; n],
        rest_lengths: vec![0.2; n],
        stiffness: Stiffness::from_section(8e9, 0.3, 0.24, 0.015, Default::default(), true)
            .unwrap(),
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: None,
    };
    let mut sys = System::new();
    sys.add_rod(spec).unwrap();
    let x = sys.initial_x();
    let mut g = vec![1.0; sys.n_vars()];
    let e = sys.energy_gradient(&x, &mut g).unwrap();
    assert!(e.total.abs() < 1e-9);
    assert!(g.iter().all(|v| v.abs() < 1e-6), "{g:?}");
}

#[test]
fn long_rods_across_chunk_boundaries() {
    // The energy pass works in chunks of 32 edges; rods of 34 and 66 edges
    // put vertices on every side of a chunk boundary.
    let mut rng = rng(9);
    let mut sys = System::new();
    for n in [34, 66] {
        let mut spec = random_rod(&mut rng, n, 0.1, 0.3, 3.0, stiff(3.0, 0.5, 0.8, 50.0));
        spec.rest_twist = Some((0..n - 1).map(|_| rng.gen_range(-0.5..0.5)).collect());
        sys.add_rod(spec).unwrap();
    }
    let x = perturb(&sys, &sys.initial_x(), &mut rng, 100.0, 2.0);
    let mut g = vec![0.0; sys.n_vars()];
    sys.energy_gradient(&x, &mut g).unwrap();
    let r = fd_check(|y| sys.energy(y).unwrap().total, &x, &g);
    assert!(
        r.rel_err <= TOL,
        "relative error {:e} at h = {:e}",
        r.rel_err,
        r.step
    );
    // Per-rod energies must not depend on the chunking either.
    for rod in 0..sys.n_rods() {
        let f = sys.frames(&x, rod).unwrap();
        let e = sys.rod_energy(&x, rod).unwrap();
        let s = stiff(3.0, 0.5, 0.8, 50.0);
        let bend: f64 = f
            .curvature
            .iter()
            .zip(&f.voronoi_lengths)
            .map(|(w, l)| {
                (s.b11 * (w[0] * w[0] + w[2] * w[2]) + s.b22 * (w[1] * w[1] + w[3] * w[3]))
                    / (2.0 * l)
            })
            .sum();
        assert!(
            rel(bend, e.bend) < 1e-12,
            "rod {rod}: bend {} vs frames {}",
            e.bend,
            bend
        );
    }
}
