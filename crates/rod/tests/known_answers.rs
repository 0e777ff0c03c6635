//! Known answers that converge as the number of edges grows.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rod::{RodSpec, Stiffness, System, TorsionModel};

fn timber() -> Stiffness {
    Stiffness::from_section(8e9, 0.3, 0.24, 0.015, TorsionModel::ThinStrip, false).unwrap()
}

fn spec(positions: Vec<[f64; 3]>, theta: Vec<f64>, directors: Vec<[f64; 3]>) -> RodSpec {
    let rest = positions
        .windows(2)
        .map(|w| (V3::from_column_slice(&w[1]) - V3::from_column_slice(&w[0])).norm())
        .collect();
    RodSpec {
        positions,
        theta,
        directors,
        rest_lengths: rest,
        stiffness: timber(),
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: None,
    }
}

fn assert_converges(name: &str, errs: &[(usize, f64)], at_200: f64) {
    for w in errs.windows(2) {
        assert!(
            w[1].1 < w[0].1,
            "{name}: error does not decrease with n: {errs:?}"
        );
    }
    let last = errs.last().unwrap();
    assert_eq!(last.0, 200);
    assert!(
        last.1 < at_200,
        "{name}: relative error {} at n = 200",
        last.1
    );
}

#[test]
fn uniform_twist_energy_and_moment() {
    // Straight rod, θ rising linearly by Φ (several turns) from first to last edge.
    let (len, phi) = (2.5, 3.0 * std::f64::consts::PI);
    let beta = timber().beta;
    let exact = beta * phi * phi / (2.0 * len);
    let mut errs = vec![];
    for n in [10, 25, 50, 100, 200] {
        let pos = (0..=n)
            .map(|i| [len * i as f64 / n as f64, 0.0, 0.0])
            .collect();
        let theta = (0..n).map(|j| phi * j as f64 / (n - 1) as f64).collect();
        let mut sys = System::new();
        sys.add_rod(spec(pos, theta, vec![[0.0, 1.0, 0.0]; n]))
            .unwrap();
        let x = sys.initial_x();
        let mut g = vec![0.0; sys.n_vars()];
        let e = sys.energy_gradient(&x, &mut g).unwrap();
        assert!(e.bend.abs() < 1e-20 * exact);
        errs.push((n, rel(e.twist, exact)));
        // End moment dE/dθ_last → GJ Φ / L; the positions feel no force.
        let moment = g[sys.theta_index(0, n - 1)];
        assert!(rel(moment, beta * phi / len) < 1.5 / n as f64);
        assert!(g[..3 * (n + 1)].iter().all(|v| v.abs() < 1e-9 * moment));
    }
    assert_converges("twist", &errs, 1e-2);
}

/// Circular arc of radius R in the xy-plane with n equal chords.
fn arc(n: usize, radius: f64, len: f64) -> Vec<[f64; 3]> {
    (0..=n)
        .map(|i| {
            let a = len / radius * i as f64 / n as f64;
            [radius * a.sin(), radius * (1.0 - a.cos()), 0.0]
        })
        .collect()
}

fn arc_errors(strong: bool, directors_in_plane: bool) -> Vec<(usize, f64)> {
    let (radius, len) = (1.7, 4.0);
    let s = timber();
    let b = if strong { s.b11 } else { s.b22 };
    let exact = 0.5 * b * len / (radius * radius);
    let mut errs = vec![];
    for n in [10, 25, 50, 100, 200] {
        let pos = arc(n, radius, len);
        // Weak axis: width m₁ along the binormal ẑ. Strong axis: width in the plane.
        // In-plane directors: ẑ × e per edge plus a bit of e (add_rod projects it away).
        let in_plane: Vec<[f64; 3]> = pos
            .windows(2)
            .map(|w| {
                arr(&(V3::z()
                    .cross(&(V3::from_column_slice(&w[1]) - V3::from_column_slice(&w[0])))
                    + (V3::from_column_slice(&w[1]) - V3::from_column_slice(&w[0])) * 0.5))
            })
            .collect();
        let (d, theta) = match (strong, directors_in_plane) {
            (false, false) => (vec![[0.0, 0.0, 1.0]; n], 0.0),
            (true, false) => (vec![[0.0, 0.0, 1.0]; n], std::f64::consts::FRAC_PI_2),
            (true, true) => (in_plane, 0.0),
            (false, true) => (in_plane, -std::f64::consts::FRAC_PI_2),
        };
        let mut sys = System::new();
        sys.add_rod(spec(pos, vec![theta; n], d)).unwrap();
        let e = sys.energy(&sys.initial_x()).unwrap();
        assert!(
            e.twist.abs() < 1e-12 * exact,
            "an arc has no twist: {}",
            e.twist
        );
        errs.push((n, rel(e.bend, exact)));
    }
    errs
}

#[test]
fn circular_arc_about_the_weak_axis() {
    assert_converges("weak-axis arc", &arc_errors(false, false), 1e-2);
    assert_converges("weak-axis arc (θ = −π/2)", &arc_errors(false, true), 1e-2);
}

#[test]
fn circular_arc_about_the_strong_axis() {
    assert_converges("strong-axis arc (θ = π/2)", &arc_errors(true, false), 1e-2);
    assert_converges("strong-axis arc", &arc_errors(true, true), 1e-2);
}

#[test]
fn frames_report_the_arc_curvature_and_panel_normal() {
    // Weak-axis arc: m₂ (panel normal) lies in the plane of the arc, and the
    // material curvature per unit length 2ω/l̄ tends to (0, ∓κ).
    let (radius, len, n) = (1.7, 4.0, 200);
    let mut sys = System::new();
    sys.add_rod(spec(
        arc(n, radius, len),
        vec![0.0; n],
        vec![[0.0, 0.0, 1.0]; n],
    ))
    .unwrap();
    let f = sys.frames(&sys.initial_x(), 0).unwrap();
    for j in 0..n {
        assert!(f.m2[j][2].abs() < 1e-12 && (f.m1[j][2] - 1.0).abs() < 1e-12);
    }
    for i in 0..n - 1 {
        let k2 = 2.0 * f.curvature[i][1] / f.voronoi_lengths[i];
        assert!(f.curvature[i][0].abs() < 1e-12);
        assert!(rel(k2.abs(), 1.0 / radius) < 1e-4, "{k2}");
    }
}

/// A planar arc whose material frame turns uniformly about the tangent (θ
/// linear, directors along the binormal, so no reference twist) bends, at
/// each vertex, in the frame turned half-way between its edges' — the
/// material angle at the vertex itself: E = Σᵢ (2 tan(α/2))² (B11 sin²φᵢ +
/// B22 cos²φᵢ)/l̄ᵢ, φᵢ = (θᵢ₋₁ + θᵢ)/2, to rounding; the reported material
/// curvatures are the same ω in both halves. Bergou's per-edge curvatures
/// (each edge's own frame) give another energy: at B11/B22 = 256 they are
/// 0.7 % off here, so the check tells the two apart.
#[test]
fn twisted_arc_bends_in_the_frame_at_the_vertex() {
    let (radius, len, n, rate) = (1.7, 4.0, 20, 0.3);
    let s = timber();
    let h = len / n as f64;
    let theta: Vec<f64> = (0..n).map(|j| rate * h * (j as f64 + 0.5) - 0.6).collect();
    let mut sys = System::new();
    sys.add_rod(spec(
        arc(n, radius, len),
        theta.clone(),
        vec![[0.0, 0.0, 1.0]; n],
    ))
    .unwrap();
    let x = sys.initial_x();
    let e = sys.energy(&x).unwrap();
    let f = sys.frames(&x, 0).unwrap();
    let kb = 2.0 * (0.5 * h / radius).tan();
    let (mut vertex, mut per_edge) = (0.0, 0.0);
    for i in 1..n {
        let il = 1.0 / f.voronoi_lengths[i - 1];
        let phi = 0.5 * (theta[i - 1] + theta[i]);
        let b = |a: f64| s.b11 * (kb * a.sin()).powi(2) + s.b22 * (kb * a.cos()).powi(2);
        vertex += il * b(phi);
        per_edge += 0.5 * il * (b(theta[i - 1]) + b(theta[i]));
        // κb = |κb| ẑ; m₂ = cos φ d₂ − sin φ ẑ, m₁ = cos φ ẑ + sin φ d₂
        let w = f.curvature[i - 1];
        let want = [-kb * phi.sin(), -kb * phi.cos()];
        for q in 0..2 {
            assert!((w[q] - want[q]).abs() < 1e-12 && (w[q + 2] - want[q]).abs() < 1e-12);
        }
    }
    assert!(rel(e.bend, vertex) < 1e-12, "{} vs {vertex}", e.bend);
    assert!(rel(per_edge, vertex) > 3e-3, "{per_edge} vs {vertex}");
}
