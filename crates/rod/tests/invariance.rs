//! Rigid-motion invariance, re-anchoring, and 2π unwrapping of the
//! reference twist along a continuation.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use nalgebra::{Rotation3, Unit};
use rod::{RodSpec, System};

fn rotated_spec(spec: &RodSpec, rot: &Rotation3<f64>, shift: &V3) -> RodSpec {
    let mut s = spec.clone();
    s.positions = spec
        .positions
        .iter()
        .map(|p| arr(&(rot * V3::from_column_slice(p) + shift)))
        .collect();
    s.directors = spec
        .directors
        .iter()
        .map(|d| arr(&(rot * V3::from_column_slice(d))))
        .collect();
    s
}

fn transform_x(sys: &System, x: &[f64], rot: &Rotation3<f64>, shift: &V3) -> Vec<f64> {
    let mut y = x.to_vec();
    for r in 0..sys.n_rods() {
        for v in 0..=sys.n_edges(r) {
            let i = sys.position_index(r, v);
            let p = rot * V3::from_column_slice(&x[i..i + 3]) + shift;
            y[i..i + 3].copy_from_slice(&arr(&p));
        }
    }
    y
}

#[test]
fn rigid_motion_leaves_energy_unchanged_and_rotates_the_gradient() {
    let mut rng = rng(31);
    let rot = Rotation3::from_axis_angle(&Unit::new_normalize(V3::new(0.3, -0.8, 0.5)), 2.1);
    let shift = V3::new(3.0, -1.0, 7.5);
    let mut a = System::new();
    let mut b = System::new();
    for n in [9, 13] {
        let spec = random_rod(&mut rng, n, 0.3, 0.5, 3.0, stiff(2.0, 0.4, 0.9, 30.0));
        b.add_rod(rotated_spec(&spec, &rot, &shift)).unwrap();
        a.add_rod(spec).unwrap();
    }
    let xa = perturb(&a, &a.initial_x(), &mut rng, 100.0, 2.0);
    let xb = transform_x(&a, &xa, &rot, &shift);
    let (mut ga, mut gb) = (vec![0.0; a.n_vars()], vec![0.0; b.n_vars()]);
    let ea = a.energy_gradient(&xa, &mut ga).unwrap();
    let eb = b.energy_gradient(&xb, &mut gb).unwrap();
    assert!(ea.total > 1.0);
    for (p, q) in [
        (ea.bend, eb.bend),
        (ea.twist, eb.twist),
        (ea.stretch, eb.stretch),
        (ea.total, eb.total),
    ] {
        assert!(rel(p, q) < 1e-12, "{p} vs {q}");
    }
    let gmax = ga.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let ga_rot = transform_x(&a, &ga, &rot, &V3::zeros());
    for (p, q) in ga_rot.iter().zip(&gb) {
        assert!((p - q).abs() < 1e-11 * gmax);
    }
}

fn assert_frames_equal(f: &rod::RodFrames, g: &rod::RodFrames, tol: f64) {
    let close3 = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(p, q)| (p - q).abs() < tol)
    };
    assert!(close3(&f.m1, &g.m1), "m1 changed");
    assert!(close3(&f.m2, &g.m2), "m2 changed");
    assert!(close3(&f.tangents, &g.tangents));
    for (p, q) in f.twist.iter().zip(&g.twist) {
        assert!((p - q).abs() < tol, "twist {p} vs {q}");
    }
    for (p, q) in f
        .curvature
        .iter()
        .flatten()
        .zip(g.curvature.iter().flatten())
    {
        assert!((p - q).abs() < tol);
    }
}

#[test]
fn reanchor_keeps_energy_and_material_frames() {
    let mut rng = rng(32);
    let mut sys = System::new();
    for n in [10, 6] {
        sys.add_rod(random_rod(
            &mut rng,
            n,
            0.3,
            0.5,
            3.0,
            stiff(2.0, 0.4, 0.9, 30.0),
        ))
        .unwrap();
    }
    let x = perturb(&sys, &sys.initial_x(), &mut rng, 110.0, 3.0);
    assert!(sys.max_source_angle(&x) > 90f64.to_radians());
    let e1 = sys.energy(&x).unwrap();
    let f1: Vec<_> = (0..2).map(|r| sys.frames(&x, r).unwrap()).collect();
    sys.reanchor(&x).unwrap();
    assert!(sys.max_source_angle(&x) < 1e-7);
    let e2 = sys.energy(&x).unwrap();
    assert!(rel(e1.total, e2.total) < 1e-12 && rel(e1.twist, e2.twist) < 1e-12);
    for r in 0..2 {
        let f2 = sys.frames(&x, r).unwrap();
        assert_frames_equal(&f1[r], &f2, 1e-12);
        // The new reference frame is the old transported one.
        for (p, q) in f1[r].d1.iter().flatten().zip(f2.d1.iter().flatten()) {
            assert!((p - q).abs() < 1e-12);
        }
        for (p, q) in sys.twist_references(r).iter().zip(&f2.reference_twist) {
            assert!((p - q).abs() < 1e-12);
        }
    }
    // After re-anchoring, the gradient is still exact (now at the source).
    let mut g = vec![0.0; sys.n_vars()];
    sys.energy_gradient(&x, &mut g).unwrap();
    let rep = fd_check(|y| sys.energy(y).unwrap().total, &x, &g);
    assert!(rep.rel_err < 1e-6, "{rep:?}");
}

/// A 4-edge rod whose edges 1..3 sweep a cone at angle α about edge 0,
/// packed in the documented layout [x₀ … x₄, θ₀ … θ₃].
fn cone_x(alpha: f64, phi: f64, theta: &[f64]) -> Vec<f64> {
    let c = V3::new(
        alpha.cos(),
        alpha.sin() * phi.cos(),
        alpha.sin() * phi.sin(),
    ) * 0.5;
    let p = [V3::new(-0.5, 0.0, 0.0), V3::zeros(), c, c * 2.0, c * 3.0];
    let mut x: Vec<f64> = p.iter().flat_map(arr).collect();
    x.extend_from_slice(theta);
    x
}

fn cone_spec(
    x: &[f64],
    theta: &[f64],
    directors: Vec<[f64; 3]>,
    refs: Option<Vec<f64>>,
) -> RodSpec {
    RodSpec {
        positions: (0..5)
            .map(|v| [x[3 * v], x[3 * v + 1], x[3 * v + 2]])
            .collect(),
        theta: theta.to_vec(),
        directors,
        rest_lengths: vec![0.5; 4],
        stiffness: stiff(1.0, 0.2, 1.0, 0.0),
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: refs,
    }
}

#[test]
fn reference_twist_unwraps_beyond_2pi_along_a_continuation() {
    // Edge 1's tangent goes once round a cone of half-angle α = 100° about
    // edge 0 in small re-anchored steps. Its parallel-transported director
    // then carries the holonomy of the loop: the reference twist at vertex 1
    // must change by the continuous value 2π(1 − cos α) ≈ 7.37 rad, not by
    // that value folded into (−π, π].
    let alpha = 100f64.to_radians();
    let theta = [0.4, -1.0, 2.0, 0.5];
    let x0 = cone_x(alpha, 0.0, &theta);
    let mut sys = System::new();
    sys.add_rod(cone_spec(&x0, &theta, vec![[0.0, 0.0, 1.0]; 4], None))
        .unwrap();
    assert_eq!(sys.initial_x(), x0);
    let start = sys.frames(&x0, 0).unwrap().reference_twist;
    let steps = 720;
    let mut x = x0.clone();
    for s in 1..=steps {
        x = cone_x(
            alpha,
            std::f64::consts::TAU * s as f64 / steps as f64,
            &theta,
        );
        sys.reanchor(&x).unwrap();
    }
    let end = sys.frames(&x, 0).unwrap();
    let expected = std::f64::consts::TAU * (1.0 - alpha.cos());
    assert!(expected > std::f64::consts::TAU);
    let dm = end.reference_twist[0] - start[0];
    assert!(
        (dm - expected).abs() < 1e-3,
        "reference twist changed by {dm}, expected {expected}"
    );
    // Vertices 2, 3 join parallel edges that moved together: no change.
    for i in 1..3 {
        assert!((end.reference_twist[i] - start[i]).abs() < 1e-9);
    }
    // The positions are back where they started, the twist is not.
    assert!(x.iter().zip(&x0).all(|(a, b)| (a - b).abs() < 1e-12));
    let e = sys.energy(&x).unwrap();
    // Re-anchoring here keeps energy and frames, with the > 2π twist intact.
    let f_before = sys.frames(&x, 0).unwrap();
    sys.reanchor(&x).unwrap();
    assert!(rel(sys.energy(&x).unwrap().total, e.total) < 1e-12);
    assert_frames_equal(&f_before, &sys.frames(&x, 0).unwrap(), 1e-12);
    // A new System built from the saved sources and references agrees.
    let saved = Some(sys.twist_references(0).to_vec());
    let mut again = System::new();
    again
        .add_rod(cone_spec(&x, &theta, f_before.d1.clone(), saved))
        .unwrap();
    assert!(rel(again.energy(&x).unwrap().total, e.total) < 1e-12);
    // Without the saved references the twist folds back by 2π: the energy differs.
    let mut folded = System::new();
    folded
        .add_rod(cone_spec(&x, &theta, f_before.d1.clone(), None))
        .unwrap();
    assert!(rel(folded.energy(&x).unwrap().twist, e.twist) > 1e-2);
}

#[test]
fn gradient_is_exact_with_accumulated_reference_twist() {
    // Same continuation, then FD at a point moved away from the new sources.
    let alpha = 100f64.to_radians();
    let theta = [0.4, -1.0, 2.0, 0.5];
    let mut sys = System::new();
    let x0 = cone_x(alpha, 0.0, &theta);
    sys.add_rod(cone_spec(&x0, &theta, vec![[0.0, 0.0, 1.0]; 4], None))
        .unwrap();
    let mut x = sys.initial_x();
    for s in 1..=200 {
        x = cone_x(
            alpha,
            1.5 * std::f64::consts::TAU * s as f64 / 200.0,
            &theta,
        );
        sys.reanchor(&x).unwrap();
    }
    let mut rng = rng(33);
    let y = perturb(&sys, &x, &mut rng, 90.0, 2.0);
    let mut g = vec![0.0; sys.n_vars()];
    sys.energy_gradient(&y, &mut g).unwrap();
    let rep = fd_check(|z| sys.energy(z).unwrap().total, &y, &g);
    assert!(rep.rel_err < 1e-6, "{rep:?}");
}
