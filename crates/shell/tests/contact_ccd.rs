//! Edge–edge distance (exact gradient and Hessian against central
//! differences, in the interior and with an end clamped) and the additive
//! CCD: conservative against an analytic time of impact, catching a step
//! that tunnels through a panel (both ends intersection-free), and not
//! flagging steps that stay clear.

mod common;

use common::*;
use rand::Rng;
use shell::contact::ccd::{edge_edge_ccd, point_triangle_ccd, time_of_impact};
use shell::contact::edge_edge::{
    closest_parameters, distance_gradient, distance_hessian, segment_distance,
};
use shell::{Topology, V3};

type P3 = [f64; 3];

/// Relative error of the gradient (against differences of d) and of the
/// Hessian (against differences of the gradient), best over a few steps.
fn fd_errors(x: &[P3; 4]) -> (f64, f64) {
    edge_edge_fd_errors(x, &distance_hessian(x).unwrap())
}

#[test]
fn edge_edge_distance_derivatives_match_differences() {
    let mut r = rng(21);
    let mut clamped = 0;
    let mut interior = 0;
    for _ in 0..200 {
        let x: [P3; 4] = std::array::from_fn(|_| {
            let v = random_v3(&mut r, 0.1);
            [v.x, v.y, v.z]
        });
        let (s, t) = closest_parameters(&x);
        // Away from the clamping borders, where the Hessian jumps.
        let near = |u: f64| u.abs() < 1e-3 || (u - 1.0).abs() < 1e-3;
        let inside = |u: f64| u > 1e-3 && u < 1.0 - 1e-3;
        if !(inside(s) || near(s)) || !(inside(t) || near(t)) || (near(s) && inside(s)) {
            continue;
        }
        if segment_distance(&x) < 1e-3 {
            continue;
        }
        if (s > 0.0 && s < 1.0) && (t > 0.0 && t < 1.0) {
            interior += 1;
        } else {
            clamped += 1;
        }
        let (eg, eh) = fd_errors(&x);
        assert!(eg <= 1e-6, "gradient error {eg:e} at s={s}, t={t}");
        assert!(eh <= 1e-5, "Hessian error {eh:e} at s={s}, t={t}");
    }
    assert!(
        interior > 10 && clamped > 10,
        "{interior} interior, {clamped} clamped"
    );
    // Brute force: d is the minimum over a parameter grid.
    for _ in 0..20 {
        let x: [P3; 4] = std::array::from_fn(|_| {
            let v = random_v3(&mut r, 0.1);
            [v.x, v.y, v.z]
        });
        let d = segment_distance(&x);
        let mut best = f64::INFINITY;
        for i in 0..=200 {
            for j in 0..=200 {
                let (s, t) = (i as f64 / 200.0, j as f64 / 200.0);
                let q: Vec<f64> = (0..3)
                    .map(|k| x[0][k] + s * (x[1][k] - x[0][k]) - x[2][k] - t * (x[3][k] - x[2][k]))
                    .collect();
                best = best.min((q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt());
            }
        }
        assert!(d <= best + 1e-12 && best - d < 2e-3, "{d} vs grid {best}");
    }
    // A wrong sign on one end's gradient fails the check.
    let x = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, -0.5, 0.3],
        [0.5, 0.5, 0.4],
    ];
    let g = distance_gradient(&x).unwrap().1;
    let step = 1e-6;
    let mut xp = x;
    xp[2][2] += step;
    let mut xm = x;
    xm[2][2] -= step;
    let fd = (segment_distance(&xp) - segment_distance(&xm)) / (2.0 * step);
    assert!((fd - g[2][2]).abs() < 1e-6 && (fd + g[2][2]).abs() > 0.1);
}

#[test]
fn point_triangle_ccd_is_conservative_and_catches_tunnelling() {
    let tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let mut r = rng(5);
    for _ in 0..100 {
        // A vertex above the triangle moving straight through it.
        let (u, v) = (r.gen_range(0.05..0.45), r.gen_range(0.05..0.45));
        let z0 = r.gen_range(0.01..0.2);
        let dz = -r.gen_range(1.01 * z0..5.0 * z0);
        let x = [[u, v, z0], tri[0], tri[1], tri[2]];
        let p = [[0.0, 0.0, dz], [0.0; 3], [0.0; 3], [0.0; 3]];
        let exact = z0 / -dz;
        let toi = point_triangle_ccd(&x, &p);
        assert!(toi <= exact && toi >= 0.8 * exact, "toi {toi} vs {exact}");
        // The same step ending short of the face: no impact.
        let p = [[0.0, 0.0, -0.5 * z0], [0.0; 3], [0.0; 3], [0.0; 3]];
        assert_eq!(point_triangle_ccd(&x, &p), 1.0);
    }
    // Rigid motion of the whole pair: the distance never changes.
    let x = [[0.2, 0.2, 0.1], tri[0], tri[1], tri[2]];
    let p = [[3.0, -1.0, 2.0]; 4];
    assert_eq!(point_triangle_ccd(&x, &p), 1.0);
}

#[test]
fn edge_edge_ccd_catches_crossing_edges() {
    // Edge A along x at z = 0.1, edge B along y at z = 0, A moving down by 0.3:
    // they meet at t = 1/3, and neither end pose has a vertex near a face.
    let x = [
        [-1.0, 0.0, 0.1],
        [1.0, 0.0, 0.1],
        [0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let p = [[0.0, 0.0, -0.3], [0.0, 0.0, -0.3], [0.0; 3], [0.0; 3]];
    let toi = edge_edge_ccd(&x, &p);
    assert!(toi <= 1.0 / 3.0 && toi > 0.25, "{toi}");
    let p = [[0.0, 0.0, -0.05], [0.0, 0.0, -0.05], [0.0; 3], [0.0; 3]];
    assert_eq!(edge_edge_ccd(&x, &p), 1.0);
}

/// Two flat square panels 2 cm apart: a step that moves the upper one 5 cm
/// down passes through the lower one although both ends are
/// intersection-free; the mesh-level CCD reports the impact near t = 0.4.
#[test]
fn mesh_ccd_catches_a_panel_tunnelling_through_another() {
    let (a, ta) = equilateral_lattice(6, 6, 0.1, 0.0);
    let (b, tb) = equilateral_lattice(6, 6, 0.1, 0.3);
    let n = a.len();
    let mut x0: Vec<V3> = a.clone();
    x0.extend(b.iter().map(|p| p + V3::new(0.05, 0.05, 0.02)));
    let mut tris = ta.clone();
    tris.extend(tb.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
    let panel: Vec<usize> = (0..tris.len())
        .map(|t| usize::from(t >= ta.len()))
        .collect();
    let mut x1 = x0.clone();
    for p in &mut x1[n..] {
        p.z -= 0.05;
    }
    let topo = Topology::build(x0.len(), &tris).unwrap();
    let toi = time_of_impact(&x0, &x1, &tris, &topo, &panel, 1 << 20);
    assert!(toi <= 0.4 && toi > 0.3, "toi {toi}");
    // Moving up instead: nothing.
    for p in &mut x1[n..] {
        p.z += 0.1;
    }
    assert_eq!(time_of_impact(&x0, &x1, &tris, &topo, &panel, 1 << 20), 1.0);
    // Past the pair limit the step counts as impacting.
    for p in &mut x1[n..] {
        p.z -= 0.1;
    }
    assert_eq!(time_of_impact(&x0, &x1, &tris, &topo, &panel, 3), 0.0);
}

/// Each vertex–triangle and edge–edge pair is tested once, from its owners'
/// triangle pair: the mesh-level time of impact lies between the least over
/// every pair of different panels and the least over the pairs whose own
/// swept boxes overlap (the only ones that can touch), on random steps of two
/// panels passing close by or through each other.
#[test]
fn mesh_ccd_tests_every_pair_that_can_touch() {
    let (a, ta) = equilateral_lattice(5, 5, 0.1, 0.0);
    let (b, tb) = equilateral_lattice(5, 5, 0.1, 0.3);
    let n = a.len();
    let mut tris = ta.clone();
    tris.extend(tb.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
    let panel: Vec<usize> = (0..tris.len())
        .map(|t| usize::from(t >= ta.len()))
        .collect();
    let mut rng = rng(31);
    let mut impacts = 0;
    for _ in 0..40 {
        let mut x0: Vec<V3> = a.clone();
        let lift = rng.gen_range(0.005..0.05);
        x0.extend(b.iter().map(|p| p + V3::new(0.03, 0.04, lift)));
        let x1: Vec<V3> = x0
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let drop = if i >= n {
                    rng.gen_range(0.0..2.0) * lift
                } else {
                    0.0
                };
                p + V3::new(
                    rng.gen_range(-0.02..0.02),
                    rng.gen_range(-0.02..0.02),
                    rng.gen_range(-0.01..0.01) - drop,
                )
            })
            .collect();
        let topo = Topology::build(x0.len(), &tris).unwrap();
        let toi = time_of_impact(&x0, &x1, &tris, &topo, &panel, 1 << 20);
        let (all, touching) = brute_force_toi(&x0, &x1, &tris, &panel);
        // (to round-off: the brute force takes each edge lowest vertex first)
        assert!(
            all <= toi + 1e-12 && toi <= touching + 1e-12,
            "{all} <= {toi} <= {touching}"
        );
        impacts += usize::from(touching < 1.0);
    }
    assert!(impacts > 5, "{impacts} steps with an impact");
}

/// The least time of impact over every pair of different panels, and over
/// those whose own swept boxes overlap.
fn brute_force_toi(x0: &[V3], x1: &[V3], tris: &[[usize; 3]], panel: &[usize]) -> (f64, f64) {
    let p = |v: V3| -> P3 { [v.x, v.y, v.z] };
    let boxed = |ids: &[usize]| {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &i in ids {
            for y in [x0[i], x1[i]] {
                for k in 0..3 {
                    lo[k] = lo[k].min(y[k]);
                    hi[k] = hi[k].max(y[k]);
                }
            }
        }
        (lo, hi)
    };
    let overlap = |a: &(P3, P3), b: &(P3, P3)| (0..3).all(|k| a.0[k] <= b.1[k] && b.0[k] <= a.1[k]);
    let (mut all, mut touching) = (1.0f64, 1.0f64);
    let mut take = |ids: [usize; 4], split: usize, c: f64| {
        all = all.min(c);
        if overlap(&boxed(&ids[..split]), &boxed(&ids[split..])) {
            touching = touching.min(c);
        }
    };
    let mut edges = std::collections::BTreeSet::new();
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (u, w) = (tri[k], tri[(k + 1) % 3]);
            edges.insert((u.min(w), u.max(w), panel[t]));
        }
    }
    let vertex_panel: std::collections::BTreeMap<usize, usize> = tris
        .iter()
        .enumerate()
        .flat_map(|(t, tri)| tri.map(|v| (v, panel[t])))
        .collect();
    for (&v, &pv) in &vertex_panel {
        for (t, tri) in tris.iter().enumerate() {
            if panel[t] != pv {
                let ids = [v, tri[0], tri[1], tri[2]];
                take(
                    ids,
                    1,
                    point_triangle_ccd(&ids.map(|i| p(x0[i])), &ids.map(|i| p(x1[i] - x0[i]))),
                );
            }
        }
    }
    let list: Vec<_> = edges.into_iter().collect();
    for (i, &(a0, a1, pa)) in list.iter().enumerate() {
        for &(b0, b1, pb) in &list[i + 1..] {
            if pa != pb {
                let ids = [a0, a1, b0, b1];
                take(
                    ids,
                    2,
                    edge_edge_ccd(&ids.map(|i| p(x0[i])), &ids.map(|i| p(x1[i] - x0[i]))),
                );
            }
        }
    }
    (all, touching)
}
