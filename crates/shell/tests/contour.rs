//! Narrow phase, broad phase and the intersection-contour push.

mod common;

use common::*;
use rand::Rng;
use shell::contact::contour::{crossing_push_with_k, saturate, ContourOptions};
use shell::contact::{edge_triangle_crossing, triangles_intersect, ContactModel};
use shell::{ShellMesh, Topology, V3};

/// A flat square patch (equilateral lattice) centred at `c`, tilted.
fn patch(n: usize, h: f64, c: V3, tilt: f64, angle: f64) -> (Vec<V3>, Vec<[usize; 3]>) {
    let (mut p, t) = equilateral_lattice(n, n, h, angle);
    let mid = p.iter().sum::<V3>() / p.len() as f64;
    for q in &mut p {
        let d = *q - mid;
        // tilt about the x axis
        *q = c + V3::new(d.x, d.y * tilt.cos(), d.y * tilt.sin());
    }
    (p, t)
}

/// A paraboloid cap z = z0 + (x²+y²)/(2R) over a lattice.
fn cap(n: usize, h: f64, z0: f64, r: f64) -> (Vec<V3>, Vec<[usize; 3]>) {
    let (mut p, t) = equilateral_lattice(n, n, h, 0.1);
    let mid = p.iter().sum::<V3>() / p.len() as f64;
    for q in &mut p {
        let d = *q - mid;
        *q = V3::new(d.x, d.y, z0 + (d.x * d.x + d.y * d.y) / (2.0 * r));
    }
    (p, t)
}

/// A saddle z = z0 + (x² − y²)/(2R) over a lattice.
fn saddle(n: usize, h: f64, z0: f64, r: f64) -> (Vec<V3>, Vec<[usize; 3]>) {
    let (mut p, t) = equilateral_lattice(n, n, h, 0.3);
    let mid = p.iter().sum::<V3>() / p.len() as f64;
    for q in &mut p {
        let d = *q - mid;
        *q = V3::new(d.x, d.y, z0 + (d.x * d.x - d.y * d.y) / (2.0 * r));
    }
    (p, t)
}

fn two_surfaces(
    a: (Vec<V3>, Vec<[usize; 3]>),
    b: (Vec<V3>, Vec<[usize; 3]>),
) -> (ShellMesh, usize) {
    let mut mesh = ShellMesh::new();
    mesh.add_mesh(&a.0, None, &a.1).unwrap();
    mesh.add_mesh(&b.0, None, &b.1).unwrap();
    (mesh, a.0.len())
}

fn model(mesh: &ShellMesh) -> (Topology, ContactModel) {
    let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
    let cm = ContactModel::new(
        mesh.positions(),
        mesh.triangles(),
        mesh.triangle_panels(),
        &topo,
        true,
    );
    (topo, cm)
}

#[test]
fn edge_crossing_point_and_weights() {
    let x = vec![
        V3::new(0.0, 0.0, 0.0),
        V3::new(1.0, 0.0, 0.0),
        V3::new(0.0, 1.0, 0.0),
        V3::new(0.2, 0.3, -1.0),
        V3::new(0.2, 0.3, 3.0),
    ];
    let hit = edge_triangle_crossing(&x, 3, 4, [0, 1, 2]).expect("crossing");
    assert!((hit.t - 0.25).abs() < 1e-14);
    assert!((hit.point - V3::new(0.2, 0.3, 0.0)).norm() < 1e-14);
    let b = hit.bary;
    assert!((b[0] - 0.5).abs() < 1e-14 && (b[1] - 0.2).abs() < 1e-14 && (b[2] - 0.3).abs() < 1e-14);
    // Outside the triangle, or not reaching the plane: no crossing.
    let mut y = x.clone();
    y[3] = V3::new(0.8, 0.8, -1.0);
    y[4] = V3::new(0.8, 0.8, 1.0);
    assert!(edge_triangle_crossing(&y, 3, 4, [0, 1, 2]).is_none());
    y[3] = V3::new(0.2, 0.2, 0.5);
    y[4] = V3::new(0.2, 0.2, 1.0);
    assert!(edge_triangle_crossing(&y, 3, 4, [0, 1, 2]).is_none());
}

#[test]
fn crossing_exactly_through_a_shared_edge_is_counted_once() {
    // Two triangles sharing edge (0,1) on the x axis; a segment pierces
    // exactly that edge. The perturbation must give it to exactly one.
    let x = vec![
        V3::new(0.0, 0.0, 0.0),
        V3::new(1.0, 0.0, 0.0),
        V3::new(0.5, 1.0, 0.0),
        V3::new(0.5, -1.0, 0.0),
        V3::new(0.5, 0.0, -1.0),
        V3::new(0.5, 0.0, 1.0),
    ];
    let a = edge_triangle_crossing(&x, 4, 5, [0, 1, 2]).is_some();
    let b = edge_triangle_crossing(&x, 4, 5, [1, 0, 3]).is_some();
    assert!(a ^ b, "counted {} times", a as u8 + b as u8);
    // Through a vertex shared by a fan: exactly one of the fan.
    let mut y = vec![V3::zeros()];
    let m = 6;
    for k in 0..m {
        let t = k as f64 * std::f64::consts::TAU / m as f64;
        y.push(V3::new(t.cos(), t.sin(), 0.0));
    }
    y.push(V3::new(0.0, 0.0, -1.0));
    y.push(V3::new(0.0, 0.0, 1.0));
    let hits = (0..m)
        .filter(|&k| {
            edge_triangle_crossing(&y, m + 1, m + 2, [0, 1 + k, 1 + (k + 1) % m]).is_some()
        })
        .count();
    assert_eq!(hits, 1);
}

#[test]
fn triangle_pairs_agree_with_an_independent_segment_test() {
    // Random triangles: the exact test must agree with a plain float
    // computation of the intersection segment away from degeneracy.
    let mut r = rng(21);
    let mut agree = 0;
    for _ in 0..3000 {
        let x: Vec<V3> = (0..6).map(|_| random_v3(&mut r, 1.0)).collect();
        let exact = triangles_intersect(&x, [0, 1, 2], [3, 4, 5]);
        // float reference: Möller-style interval overlap on the line of planes
        let n1 = (x[1] - x[0]).cross(&(x[2] - x[0]));
        let n2 = (x[4] - x[3]).cross(&(x[5] - x[3]));
        let d1: Vec<f64> = (3..6).map(|i| n1.dot(&(x[i] - x[0]))).collect();
        let d2: Vec<f64> = (0..3).map(|i| n2.dot(&(x[i] - x[3]))).collect();
        let sep = |d: &[f64]| d.iter().all(|v| *v > 0.0) || d.iter().all(|v| *v < 0.0);
        let reference = if sep(&d1) || sep(&d2) {
            false
        } else {
            let dir = n1.cross(&n2);
            let interval = |tri: [usize; 3], d: &[f64]| {
                // points where edges cross the other plane, projected on dir
                let mut ts = Vec::new();
                for k in 0..3 {
                    let (i, j) = (k, (k + 1) % 3);
                    if (d[i] > 0.0) != (d[j] > 0.0) {
                        let p = x[tri[i]] + (x[tri[j]] - x[tri[i]]) * (d[i] / (d[i] - d[j]));
                        ts.push(dir.dot(&p));
                    }
                }
                let lo = ts.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (lo, hi)
            };
            let (a0, a1) = interval([0, 1, 2], &d2);
            let (b0, b1) = interval([3, 4, 5], &d1);
            a0.max(b0) <= a1.min(b1)
        };
        assert_eq!(exact, reference);
        agree += exact as usize;
    }
    assert!(agree > 100, "too few intersecting samples ({agree})");
}

#[test]
fn bvh_broad_phase_finds_every_intersecting_pair() {
    // A soup of random small triangles: the BVH candidates must contain all
    // pairs found by brute force, and the exhaustive sweep must equal brute force.
    let mut r = rng(8);
    let mut pts = Vec::new();
    let mut tris = Vec::new();
    for i in 0..600 {
        let c = random_v3(&mut r, 1.0);
        for _ in 0..3 {
            pts.push(c + random_v3(&mut r, 0.15));
        }
        tris.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    let mut mesh = ShellMesh::new();
    mesh.add_mesh(&pts, None, &tris).unwrap();
    let (_, mut cm) = model(&mesh);
    let brute = cm.brute_force_pairs(&pts);
    assert!(brute.len() > 30, "only {} pairs", brute.len());
    assert_eq!(cm.exhaustive_pairs(&pts), brute);
    let mut crossings = Vec::new();
    let n = cm.detect(&pts, &mut crossings).unwrap();
    assert_eq!(n, brute.len());
    // Move everything and refit: still exact.
    let moved: Vec<V3> = pts
        .iter()
        .map(|p| p * 1.3 + V3::new(0.5, 0.0, 0.0) + random_v3(&mut r, 0.02))
        .collect();
    let brute2 = cm.brute_force_pairs(&moved);
    assert_eq!(cm.detect(&moved, &mut crossings).unwrap(), brute2.len());
    assert_eq!(cm.exhaustive_pairs(&moved), brute2);
}

#[test]
fn exhaustive_sweep_along_any_axis_equals_brute_force() {
    // Soups squeezed along one axis (a band in x, y or z, as a strip running
    // along another axis is): the sweep then goes along a wide axis, and still
    // finds exactly the pairs brute force finds.
    for (axis, seed) in [(0, 11), (1, 12), (2, 13)] {
        let mut r = rng(seed);
        let mut squeeze = V3::new(1.0, 1.0, 1.0);
        squeeze[axis] = 0.02;
        let mut pts = Vec::new();
        let mut tris = Vec::new();
        for i in 0..500 {
            let c = random_v3(&mut r, 1.0).component_mul(&squeeze);
            for _ in 0..3 {
                pts.push(c + random_v3(&mut r, 0.12));
            }
            tris.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        let mut mesh = ShellMesh::new();
        mesh.add_mesh(&pts, None, &tris).unwrap();
        let (_, cm) = model(&mesh);
        let brute = cm.brute_force_pairs(&pts);
        assert!(brute.len() > 30, "axis {axis}: only {} pairs", brute.len());
        assert_eq!(cm.exhaustive_pairs(&pts), brute, "axis {axis}");
    }
}

/// Net push on surface A (vertices `0..na`), with a given k.
fn net_push(mesh: &ShellMesh, x: &[V3], na: usize, k: f64) -> (V3, usize) {
    let (topo, mut cm) = model(mesh);
    let mut crossings = Vec::new();
    let pairs = cm.detect(x, &mut crossings).unwrap();
    let mut push = vec![V3::zeros(); x.len()];
    for c in &crossings {
        if let Some(g) =
            crossing_push_with_k(x, mesh.triangles(), c, topo.edge_triangles[c.edge], k)
        {
            push[c.p] += g * (1.0 - c.hit.t);
            push[c.q] += g * c.hit.t;
            for (v, w) in mesh.triangles()[c.triangle].iter().zip(c.hit.bary) {
                push[*v] -= g * w;
            }
        }
    }
    let total: V3 = push.iter().sum();
    assert!(
        total.norm() < 1e-9 * (1.0 + crossings.len() as f64),
        "pushes must sum to zero: {total:?}"
    );
    (push[..na].iter().sum(), pairs)
}

fn contour_fd(mesh: &ShellMesh, x: &[V3], na: usize) -> V3 {
    let (_, cm) = model(mesh);
    let h = 1e-7;
    let mut g = V3::zeros();
    for d in 0..3 {
        let shift = |s: f64| {
            let mut y = x.to_vec();
            for p in &mut y[..na] {
                p[d] += s;
            }
            y
        };
        g[d] = (cm.contour_length(&shift(h)) - cm.contour_length(&shift(-h))) / (2.0 * h);
    }
    g
}

#[test]
fn push_sum_is_twice_the_contour_length_gradient() {
    // Tilted plane patches crossing (contour open on both), and a cap
    // through a plane (closed contour, mixed crossings).
    let configs = vec![
        (
            false,
            two_surfaces(
                patch(12, 0.1, V3::zeros(), 0.0, 0.0),
                patch(12, 0.1, V3::new(0.13, 0.05, 0.01), 0.7, 0.4),
            ),
        ),
        (
            false,
            two_surfaces(
                patch(12, 0.1, V3::zeros(), 0.2, 0.1),
                cap(14, 0.08, -0.15, 0.6),
            ),
        ),
        (
            true,
            two_surfaces(cap(12, 0.1, 0.0, -0.8), cap(13, 0.09, -0.2, 0.7)),
        ),
        (
            true,
            two_surfaces(saddle(13, 0.09, 0.02, 0.9), cap(12, 0.1, -0.15, 0.6)),
        ),
    ];
    for (curved, (mesh, na)) in configs {
        let x = mesh.positions().to_vec();
        let (push2, pairs) = net_push(&mesh, &x, na, 2.0);
        assert!(pairs > 5, "configuration must intersect ({pairs})");
        let fd = contour_fd(&mesh, &x, na);
        let err = (push2 + fd * 2.0).norm() / fd.norm();
        assert!(
            err < 1e-5,
            "k=2: push {push2:?} vs -2∇L {:?} (rel {err:e})",
            -fd * 2.0
        );
        // The original k = 1 is not the gradient when both surfaces are
        // curved. (If one is flat, the R terms cancel exactly — the contour
        // kinks only at the other surface's crossings, a closed polygon whose
        // unit edge vectors sum to zero — and every k gives k·(−∇L).)
        if !curved {
            continue;
        }
        let (push1, _) = net_push(&mesh, &x, na, 1.0);
        let best = (1..=4)
            .map(|s| (push1 + fd * s as f64).norm() / fd.norm())
            .fold(f64::INFINITY, f64::min);
        assert!(best > 1e-3, "k=1 unexpectedly matched ({best:e})");
    }
}

#[test]
fn crossing_patches_separate_under_the_push_alone() {
    let (mesh, na) = two_surfaces(
        patch(14, 0.08, V3::zeros(), 0.0, 0.0),
        cap(14, 0.08, -0.12, 0.6),
    );
    let (topo, mut cm) = model(&mesh);
    let mut x = mesh.positions().to_vec();
    let opts = ContourOptions { h0: 0.004, g0: 1.0 };
    let mut crossings = Vec::new();
    let start = cm.detect(&x, &mut crossings).unwrap();
    assert!(start > 10);
    let mut iterations = 0;
    while cm.detect(&x, &mut crossings).unwrap() > 0 {
        iterations += 1;
        assert!(iterations < 2000, "still intersecting");
        let mut push = vec![V3::zeros(); x.len()];
        cm.accumulate_push(&x, &crossings, &mut push);
        for (p, g) in x.iter_mut().zip(&push) {
            *p += saturate(g, &opts);
        }
        let _ = &topo;
    }
    assert!(cm.exhaustive_pairs(&x).is_empty());
    // The order is restored on the side needing less motion: at the centre
    // the cap's bottom is now above the plane (it started 0.12 below).
    let centre = |range: std::ops::Range<usize>| {
        range
            .min_by(|&i, &j| {
                let (a, b) = (x[i], x[j]);
                (a.x * a.x + a.y * a.y).total_cmp(&(b.x * b.x + b.y * b.y))
            })
            .unwrap()
    };
    let a = centre(0..na);
    let b = centre(na..x.len());
    assert!(
        x[b].z > x[a].z,
        "cap centre {} vs plane centre {}",
        x[b].z,
        x[a].z
    );
}

#[test]
fn saturation_bounds_the_displacement() {
    let o = ContourOptions { h0: 0.01, g0: 2.0 };
    let small = saturate(&V3::new(1e-3, 0.0, 0.0), &o);
    assert!((small.x - 0.01 * 1e-3 / 2.0).abs() < 1e-12);
    let big = saturate(&V3::new(1e9, -1e9, 0.0), &o);
    assert!(big.norm() <= 0.01 + 1e-15);
    let inf = saturate(&V3::new(f64::INFINITY, 0.0, 0.0), &o);
    assert!(inf.norm() <= 0.01 + 1e-15 && inf.x > 0.0);
    let nan = saturate(&V3::new(f64::NAN, 0.0, 0.0), &o);
    assert!(nan.iter().all(|v| v.is_finite()));
    let mut r = rng(3);
    for _ in 0..100 {
        let g = random_v3(&mut r, 10.0) * r.gen_range(0.0..100.0);
        assert!(saturate(&g, &o).norm() <= o.h0 * (1.0 + 1e-12));
    }
}
