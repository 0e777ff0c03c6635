//! The log-barrier contact of the static Newton solve: b and its
//! derivatives against differences; each pair's gradient against central
//! differences of its energy and its Hessian against central differences of
//! its gradient, vertex–triangle (face, edge and corner regions) and
//! edge–edge, at random configurations within range; a Hessian without the
//! b'∇²d part (or with its sign flipped) failing the same check; the
//! projection giving a positive semi-definite matrix that is the Hessian
//! itself where that already is; the assembled simulation barrier against
//! differences of its forces; a Newton solve of two panels pressed
//! together ending at rest with the faces apart; and the same solve with a
//! tolerance it cannot reach ending as stalled.

mod common;

use common::*;
use rand::Rng;
use shell::contact::barrier::{
    barrier, barrier_derivatives, pair_energy, pair_gradient, pair_hessian, project_psd,
    BarrierParams, PairKind,
};
use shell::newton::{solve, NewtonOptions, NewtonStatus, STALL_WINDOW};
use shell::{Material, RodStrip, ShellMesh, Simulation, SimulationOptions, StripOptions, V3};

type P3 = [f64; 3];

const PARAMS: BarrierParams = BarrierParams {
    offset: 0.01,
    width: 0.002,
    stiffness: 3.0e5,
};

#[test]
fn barrier_function_and_its_derivatives() {
    let dhat = 0.002;
    assert_eq!(barrier(dhat, dhat), 0.0);
    assert_eq!(barrier(2.0 * dhat, dhat), 0.0);
    assert!(barrier(0.0, dhat).is_infinite());
    assert!(barrier(-1e-3, dhat).is_infinite());
    assert!(barrier_derivatives(0.0, dhat).is_none());
    for &s in &[1e-5, 3e-4, 1e-3, 1.9e-3] {
        let (b, db, ddb) = barrier_derivatives(s, dhat).unwrap();
        assert!(b > 0.0 && db < 0.0 && ddb > 0.0, "{s}: {b} {db} {ddb}");
        let h = 1e-7 * s;
        let fd1 = (barrier(s + h, dhat) - barrier(s - h, dhat)) / (2.0 * h);
        let fd2 = (barrier_derivatives(s + h, dhat).unwrap().1
            - barrier_derivatives(s - h, dhat).unwrap().1)
            / (2.0 * h);
        assert!((fd1 - db).abs() <= 1e-6 * db.abs(), "{s}: b' {db} vs {fd1}");
        assert!(
            (fd2 - ddb).abs() <= 1e-5 * ddb.abs(),
            "{s}: b'' {ddb} vs {fd2}"
        );
    }
    // C² at s = d̂: value and both derivatives vanish from below
    let (b, db, ddb) = barrier_derivatives(dhat * (1.0 - 1e-6), dhat).unwrap();
    assert!(b.abs() < 1e-20 && db.abs() < 1e-12 && ddb.abs() < 1e-5);
}

fn flat(g: &[P3; 4]) -> [f64; 12] {
    std::array::from_fn(|i| g[i / 3][i % 3])
}

/// Relative errors (gradient vs differences of E, Hessian vs differences of
/// the gradient), best over steps 10⁻⁵…10⁻⁸ m.
fn fd_errors(kind: PairKind, x: &[P3; 4], p: &BarrierParams, h: &[[f64; 12]; 12]) -> (f64, f64) {
    let energy = |x: &[P3; 4]| pair_energy(kind, x, p);
    let grad = |x: &[P3; 4]| flat(&pair_gradient(kind, x, p).unwrap().1);
    stencil_fd_errors(&energy, &grad, x, h, 5..9)
}

/// A random vertex–triangle pair at distance offset + u·d̂ (u ∈ (0.1, 0.9))
/// over the triangle's face, one of its edges or one of its corners.
fn point_triangle_case(rng: &mut Rng64, region: usize) -> [P3; 4] {
    let a = random_v3(rng, 0.02);
    let b = a + V3::new(0.05, 0.0, 0.0) + random_v3(rng, 0.01);
    let c = a + V3::new(0.01, 0.05, 0.0) + random_v3(rng, 0.01);
    let n = (b - a).cross(&(c - a)).normalize();
    let q = match region {
        0 => (a + b + c) / 3.0,
        1 => 0.5 * (a + b),
        _ => a,
    };
    let outward = match region {
        0 => n,
        1 => {
            let e = (b - a).normalize();
            let away = q - (a + b + c) / 3.0;
            (n + (away - e * away.dot(&e)).normalize()).normalize()
        }
        _ => (n + (a - (a + b + c) / 3.0).normalize()).normalize(),
    };
    let u: f64 = rng.gen_range(0.1..0.9);
    let p = q + outward * (PARAMS.offset + u * PARAMS.width);
    let r = |v: V3| [v.x, v.y, v.z];
    [r(p), r(a), r(b), r(c)]
}

/// Two random edges crossing at distance offset + u·d̂, closest points
/// interior.
fn edge_edge_case(rng: &mut Rng64) -> [P3; 4] {
    let a0 = random_v3(rng, 0.02);
    let dir_a = V3::new(1.0, 0.0, 0.0) + random_v3(rng, 0.2);
    let dir_b = V3::new(0.0, 1.0, 0.0) + random_v3(rng, 0.2);
    let n = dir_a.cross(&dir_b).normalize();
    let (s, t): (f64, f64) = (rng.gen_range(0.3..0.7), rng.gen_range(0.3..0.7));
    let u: f64 = rng.gen_range(0.1..0.9);
    let ca = a0 + dir_a * (0.05 * s);
    let cb = ca + n * (PARAMS.offset + u * PARAMS.width);
    let b0 = cb - dir_b * (0.05 * t);
    let r = |v: V3| [v.x, v.y, v.z];
    [r(a0), r(a0 + dir_a * 0.05), r(b0), r(b0 + dir_b * 0.05)]
}

fn cases() -> Vec<(PairKind, [P3; 4])> {
    let mut rng = rng(7);
    let mut out = Vec::new();
    for i in 0..12 {
        out.push((
            PairKind::PointTriangle,
            point_triangle_case(&mut rng, i % 3),
        ));
        out.push((PairKind::EdgeEdge, edge_edge_case(&mut rng)));
    }
    out
}

#[test]
fn pair_gradients_and_hessians_match_central_differences() {
    for (kind, x) in cases() {
        let h = pair_hessian(kind, &x, &PARAMS).expect("in range");
        let (eg, eh) = fd_errors(kind, &x, &PARAMS, &h);
        assert!(eg < 1e-6, "{kind:?} gradient error {eg:.2e} at {x:?}");
        assert!(eh < 1e-5, "{kind:?} Hessian error {eh:.2e} at {x:?}");
    }
}

#[test]
fn a_hessian_without_the_distance_curvature_fails_the_check() {
    // κ b''∇d∇dᵀ alone (b'∇²d dropped), and with the b'∇²d part's sign flipped
    let mut failed = [0usize; 2];
    let all = cases();
    for (kind, x) in &all {
        let h = pair_hessian(*kind, x, &PARAMS).unwrap();
        let (d, g) = match kind {
            PairKind::PointTriangle => shell::contact::point_triangle::distance_gradient(x),
            PairKind::EdgeEdge => shell::contact::edge_edge::distance_gradient(x),
        }
        .unwrap();
        let (_, _, ddb) = barrier_derivatives(d - PARAMS.offset, PARAMS.width).unwrap();
        let g = flat(&g);
        let gn: [[f64; 12]; 12] =
            std::array::from_fn(|i| std::array::from_fn(|j| PARAMS.stiffness * ddb * g[i] * g[j]));
        let flipped: [[f64; 12]; 12] =
            std::array::from_fn(|i| std::array::from_fn(|j| 2.0 * gn[i][j] - h[i][j]));
        for (k, wrong) in [gn, flipped].iter().enumerate() {
            if fd_errors(*kind, x, &PARAMS, wrong).1 > 1e-3 {
                failed[k] += 1;
            }
        }
    }
    assert_eq!(failed, [all.len(), all.len()], "wrong Hessians passing");
}

#[test]
fn projection_is_psd_and_keeps_psd_matrices() {
    let mut changed = 0;
    for (kind, x) in cases() {
        let h = pair_hessian(kind, &x, &PARAMS).unwrap();
        let mut p = h;
        project_psd(&mut p);
        let m = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|i, j| p[i][j]);
        let scale = m.norm();
        let low = m.symmetric_eigen().eigenvalues.min();
        assert!(
            low >= -1e-9 * scale,
            "{kind:?}: eigenvalue {low:.3e} of {scale:.3e}"
        );
        let hm = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|i, j| h[i][j]);
        if hm.symmetric_eigen().eigenvalues.min() >= 0.0 {
            assert!((m - hm).norm() <= 1e-12 * scale);
        } else {
            changed += 1;
        }
        // the projection keeps the stiffness along the contact normal
        assert!((m - hm).norm() < hm.norm());
    }
    assert!(changed > 0, "no indefinite case: the test checks nothing");
}

/// Two flat strips 0.2 m wide, B above A by `gap0`, crossing at right
/// angles; A clamped at both ends, B's ends clamped and moved down by `drop`.
fn crossing(gap0: f64, drop: f64) -> Simulation {
    let mut mesh = ShellMesh::new();
    let (xa, ma) = straight_rod(12, 1.2, V3::new(-0.6, 0.0, 0.0));
    let xb: Vec<V3> = (0..=12)
        .map(|i| V3::new(0.0, -0.6 + 0.1 * i as f64, gap0))
        .collect();
    let mb = vec![V3::new(-1.0, 0.0, 0.0); 12];
    for (x, m1) in [(&xa, &ma), (&xb, &mb)] {
        let rod = RodStrip {
            centreline: x,
            m1,
            width: 0.2,
        };
        mesh.add_strip(rod, &StripOptions::default()).unwrap();
    }
    let mut sim =
        Simulation::with_material(mesh, Material::timber(0.01), SimulationOptions::default())
            .unwrap();
    sim.fix_supports().unwrap();
    let mut x = sim.positions().to_vec();
    let vp = sim.mesh().vertex_panels().to_vec();
    for (i, f) in sim.fixed().iter().enumerate() {
        if *f && vp[i] == 1 {
            x[i].z -= drop;
        }
    }
    sim.set_positions(&x).unwrap();
    sim.refresh_contact().unwrap();
    sim
}

#[test]
fn assembled_barrier_matches_differences_of_its_forces() {
    // B resting 0.4 mm into the barrier's range over A's face
    let mut sim = crossing(0.0104, 0.0);
    sim.release_all(); // every vertex's force is −∂Π/∂x
    sim.set_barrier(&[0.01, 0.01], 0.05, None, &[]).unwrap();
    assert!(sim.active_barrier_pairs() > 0);
    let x = sim.positions().to_vec();
    let e = |y: &[V3]| sim.potential_at(y);
    let f = sim.forces();
    let g: Vec<V3> = f.iter().map(|v| -v).collect();
    let err = fd_gradient_error(&x, &g, &e, 1e-3);
    assert!(
        err < 1e-5,
        "barrier forces vs differences of the potential: {err:.2e}"
    );
    // without the barrier the forces differ (the test sees the term)
    let mut plain = crossing(0.0104, 0.0);
    plain.release_all();
    plain.set_barrier(&[0.01, 0.01], 0.05, None, &[]).unwrap();
    plain.clear_barrier();
    let f0 = plain.forces();
    let diff = f
        .iter()
        .zip(&f0)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(diff > 1.0, "barrier forces {diff:.3e} N");
}

#[test]
fn newton_rests_two_pressed_strips_with_the_faces_apart() {
    // B's supports pushed 30 mm down through where A is: only contact holds it
    let mut sim = crossing(0.012, 0.03);
    sim.set_barrier(&[0.01, 0.01], 0.05, None, &[]).unwrap();
    let tol = 1e-6 * sim.reactions().iter().map(|r| r.norm()).fold(1.0, f64::max);
    let mut polls = 0;
    let out = solve(
        &mut sim,
        NewtonOptions {
            max_iterations: 100,
            tolerance: tol,
            repulsion_curvature: true,
            contacts_ahead: true,
        },
        |_| {
            polls += 1;
            true
        },
    )
    .unwrap();
    assert_eq!(out.status, NewtonStatus::Converged, "{out:?}");
    assert!(out.residual <= tol && sim.residual() <= tol);
    assert!(polls >= out.iterations);
    assert!(sim.intersections().is_empty());
    // every vertex–face pair of the two strips at least the gap apart
    let x = sim.positions();
    let tris = sim.mesh().triangles();
    let tp = sim.mesh().triangle_panels();
    let vp = sim.mesh().vertex_panels();
    let mut least = f64::INFINITY;
    for (v, p) in x.iter().enumerate() {
        for (t, tri) in tris.iter().enumerate() {
            if tp[t] != vp[v] {
                let d = shell::contact::repulsion::point_triangle_distance(
                    p, &x[tri[0]], &x[tri[1]], &x[tri[2]],
                );
                least = least.min(d);
            }
        }
    }
    assert!(least >= 0.01, "faces overlap: closest pair {least:.4} m");
    assert!(least < 0.0115, "no contact: closest pair {least:.4} m");
    // stopping early through the poll
    let mut again = crossing(0.012, 0.03);
    again.set_barrier(&[0.01, 0.01], 0.05, None, &[]).unwrap();
    let stopped = solve(
        &mut again,
        NewtonOptions {
            max_iterations: 100,
            tolerance: tol,
            repulsion_curvature: true,
            contacts_ahead: true,
        },
        |it| it.iteration < 2,
    )
    .unwrap();
    assert_eq!(stopped.status, NewtonStatus::Stopped);
    assert_eq!(stopped.iterations, 2);
}

/// A solve that cannot reach its tolerance (0: below the forces' round-off, at
/// rest on the barrier) ends as stalled, a tenth of the way to its limit.
/// Without the check it goes on for 64 iterations, the line searches accepting steps
/// whose potential change is round-off, until one fails (on the strip
/// resting on another of `tests/test_shell_static.py` it runs to the limit).
#[test]
fn newton_stops_a_stalled_solve_well_before_its_iteration_limit() {
    let mut sim = crossing(0.012, 0.03);
    sim.set_barrier(&[0.01, 0.01], 0.05, None, &[]).unwrap();
    let tol = 1e-6 * sim.reactions().iter().map(|r| r.norm()).fold(1.0, f64::max);
    let options = |tolerance| NewtonOptions {
        max_iterations: 1000,
        tolerance,
        repulsion_curvature: true,
        contacts_ahead: true,
    };
    let first = solve(&mut sim, options(tol), |_| true).unwrap();
    assert_eq!(first.status, NewtonStatus::Converged, "{first:?}");
    let start = sim.residual();
    let mut residuals = Vec::new();
    let out = solve(&mut sim, options(0.0), |it| {
        residuals.push(it.residual);
        true
    })
    .unwrap();
    assert_eq!(out.status, NewtonStatus::Stalled, "{out:?}");
    assert!(
        out.iterations >= STALL_WINDOW && out.iterations <= 100,
        "stalled after {} iterations",
        out.iterations
    );
    // the last STALL_WINDOW iterates lowered neither the residual's record
    // nor the potential beyond its round-off
    let best = residuals.iter().copied().fold(f64::INFINITY, f64::min);
    let before = residuals[..residuals.len() - STALL_WINDOW + 1]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best, before);
    // it ends at an iterate of the stalled window with the lowest residual,
    // intersection-free with the faces apart
    assert!(out.residual <= residuals[residuals.len() - STALL_WINDOW]);
    assert!(out.residual == sim.residual() && out.residual.is_finite());
    assert!(sim.intersections().is_empty() && sim.potential().is_finite());
    println!(
        "converged in {}, then stalled after {} iterations at {:.3e} N (from {start:.3e} N)",
        first.iterations, out.iterations, out.residual
    );
}

/// The pressed X-crossing of two strips with and without the contacts ahead:
/// both at rest, crossing-free (every step CCD-capped either way), and the
/// contacts ahead taken where a step is cut short.
#[test]
fn newton_with_contacts_ahead_rests_the_pressed_strips() {
    let run = |ahead: bool| {
        let mut sim = crossing(0.012, 0.03);
        sim.set_barrier(&[0.01, 0.01], 0.05, None, &[]).unwrap();
        let tol = 1e-6 * sim.reactions().iter().map(|r| r.norm()).fold(1.0, f64::max);
        let out = solve(
            &mut sim,
            NewtonOptions {
                max_iterations: 200,
                tolerance: tol,
                repulsion_curvature: true,
                contacts_ahead: ahead,
            },
            |_| true,
        )
        .unwrap();
        assert_eq!(out.status, NewtonStatus::Converged, "{out:?}");
        assert!(sim.intersections().is_empty());
        (out.iterations, out.ahead_pairs, out.impact_limited)
    };
    let on = run(true);
    let off = run(false);
    println!("with contacts ahead {on:?}, without {off:?} (iterations, pairs ahead, capped)");
    assert_eq!(off.1, 0);
    assert!(
        on.1 > 0,
        "no step reached a contact ahead: the test checks nothing"
    );
}

#[test]
fn time_of_impact_with_an_offset_stops_before_the_faces_touch() {
    use shell::contact::ccd::{additive_ccd, additive_ccd_offset};
    // a vertex 50 mm over a triangle, moving 80 mm straight down (through it)
    let x: [P3; 4] = [
        [0.2, 0.2, 0.05],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let p: [P3; 4] = [[0.0, 0.0, -0.08], [0.0; 3], [0.0; 3], [0.0; 3]];
    let dist = |t: f64| 0.05 - 0.08 * t;
    let pt = |y: &[P3; 4]| PairKind::PointTriangle.distance(y);
    let plain = additive_ccd(&x, &p, 1, pt);
    let offset = additive_ccd_offset(&x, &p, 1, pt, 0.01);
    // conservative: before the contact at the offset (t = 0.5) and at d = 0 (t = 0.625)
    assert!(offset < 0.5 && dist(offset) > 0.01, "offset toi {offset}");
    assert!(plain < 0.625 && dist(plain) > 0.0, "toi {plain}");
    assert!(offset > 0.4 && plain > offset, "{offset} {plain}");
    // no impact on a step that stays outside the offset; none allowed from inside it
    let short: [P3; 4] = [[0.0, 0.0, -0.03], [0.0; 3], [0.0; 3], [0.0; 3]];
    assert_eq!(additive_ccd_offset(&x, &short, 1, pt, 0.01), 1.0);
    assert_eq!(additive_ccd_offset(&x, &short, 1, pt, 0.06), 0.0);
}
