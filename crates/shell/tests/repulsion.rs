//! Thickness-aware proximity repulsion (contact/repulsion.rs): closest
//! points by region, exact gradients (FD), zero net force, zero energy
//! beyond δ, the crossing exclusion, and two strips within each other's
//! thickness relaxing until their faces are apart.

mod common;

use common::*;
use rand::Rng;
use shell::contact::repulsion::{
    closest_point_triangle, distance_gradient, pair_energy, pair_gauss_newton, pair_gradient,
    point_triangle_distance, Region,
};
use shell::contact::{ContactModel, Repulsion};
use shell::{
    ContactOptions, Material, RodStrip, ShellMesh, Simulation, SimulationOptions, StripOptions,
    Topology, V3,
};

const K: f64 = 3.0;
const DELTA: f64 = 0.02;

/// A random, reasonably shaped triangle of size ~0.1 about the origin.
fn random_triangle(r: &mut Rng64) -> [V3; 3] {
    loop {
        let t = [random_v3(r, 0.1), random_v3(r, 0.1), random_v3(r, 0.1)];
        let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
        let longest = (t[1] - t[0])
            .norm()
            .max((t[2] - t[0]).norm())
            .max((t[2] - t[1]).norm());
        // smallest altitude at least 20 % of the longest edge
        if n.norm() / longest > 0.2 * longest && longest > 0.05 {
            return t;
        }
    }
}

/// FD check of the pair gradient at p against triangle t; returns the error.
fn pair_fd_error(p: V3, t: &[V3; 3]) -> f64 {
    let x = vec![p, t[0], t[1], t[2]];
    let (_, gp, gt, _) = pair_gradient(&x[0], [&x[1], &x[2], &x[3]], K, DELTA).expect("active");
    let g = vec![gp, gt[0], gt[1], gt[2]];
    let e = |y: &[V3]| pair_energy(&y[0], [&y[1], &y[2], &y[3]], K, DELTA);
    fd_gradient_error(&x, &g, &e, DELTA)
}

/// A random point at distance in (0.1δ, 0.9δ) from triangle `t` whose
/// closest point lies in a region accepted by `want`.
fn point_in_region(r: &mut Rng64, t: &[V3; 3], want: impl Fn(Region) -> bool) -> V3 {
    let n = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
    for _ in 0..100_000 {
        // barycentric-ish sample, possibly outside the triangle
        let (u, v) = (r.gen_range(-0.4..1.2), r.gen_range(-0.4..1.2));
        let base = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
        let h = r.gen_range(-0.9..0.9) * DELTA;
        let p = base + n * h + random_v3(r, 0.2 * DELTA);
        let c = closest_point_triangle(&p, &t[0], &t[1], &t[2]);
        let d = (p - c.point).norm();
        if want(c.region) && d > 0.1 * DELTA && d < 0.9 * DELTA {
            // stay clear of the region borders: the FD stencil (≤ 1e-2 δ)
            // must not leave the region
            let moved = [V3::x(), V3::y(), V3::z()].iter().all(|e| {
                [1.0, -1.0].iter().all(|s| {
                    let q = p + e * (s * 0.02 * DELTA);
                    closest_point_triangle(&q, &t[0], &t[1], &t[2]).region == c.region
                })
            });
            if moved {
                return p;
            }
        }
    }
    panic!("no point found in the region");
}

#[test]
fn closest_point_regions_and_distances_are_right() {
    let a = V3::new(0.0, 0.0, 0.0);
    let b = V3::new(1.0, 0.0, 0.0);
    let c = V3::new(0.0, 1.0, 0.0);
    let cases = [
        (V3::new(0.2, 0.3, 0.5), Region::Face, 0.5),
        (V3::new(0.5, -0.4, 0.3), Region::Edge(0, 1), 0.5),
        (V3::new(-0.3, 0.5, -0.4), Region::Edge(0, 2), 0.5),
        (
            V3::new(0.8, 0.8, 0.0),
            Region::Edge(1, 2),
            0.6 / 2f64.sqrt(),
        ),
        (V3::new(-0.3, -0.4, 0.0), Region::Vertex(0), 0.5),
        (V3::new(1.3, -0.4, 0.0), Region::Vertex(1), 0.5),
        (V3::new(0.0, 1.6, 0.8), Region::Vertex(2), 1.0),
    ];
    for (p, region, d) in cases {
        let cl = closest_point_triangle(&p, &a, &b, &c);
        assert_eq!(cl.region, region, "p = {p:?}");
        let dist = point_triangle_distance(&p, &a, &b, &c);
        assert!((dist - d).abs() < 1e-12, "p = {p:?}: {dist} vs {d}");
        let w = cl.weights;
        assert!(w.iter().all(|&w| w >= 0.0) && (w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((cl.point - (a * w[0] + b * w[1] + c * w[2])).norm() < 1e-12);
    }
    // Brute force: the distance is the minimum over a fine barycentric grid.
    let mut r = rng(3);
    for _ in 0..50 {
        let t = random_triangle(&mut r);
        let p = random_v3(&mut r, 0.15);
        let d = point_triangle_distance(&p, &t[0], &t[1], &t[2]);
        let mut best = f64::INFINITY;
        let n = 200;
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let q = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
                best = best.min((p - q).norm());
            }
        }
        assert!(d <= best + 1e-12, "closest point not closest: {d} > {best}");
        assert!(best - d < 2e-3, "grid minimum {best} far from {d}");
    }
}

#[test]
fn pair_gradient_matches_finite_differences_in_the_face_region() {
    let mut r = rng(11);
    for _ in 0..25 {
        let t = random_triangle(&mut r);
        let p = point_in_region(&mut r, &t, |g| g == Region::Face);
        let err = pair_fd_error(p, &t);
        assert!(err <= 1e-6, "face region: relative FD error {err:e}");
    }
}

#[test]
fn pair_gradient_matches_finite_differences_in_the_edge_region() {
    let mut r = rng(12);
    for _ in 0..25 {
        let t = random_triangle(&mut r);
        let p = point_in_region(&mut r, &t, |g| matches!(g, Region::Edge(..)));
        let err = pair_fd_error(p, &t);
        assert!(err <= 1e-6, "edge region: relative FD error {err:e}");
    }
}

#[test]
fn pair_gradient_matches_finite_differences_in_the_vertex_region() {
    let mut r = rng(13);
    for _ in 0..25 {
        let t = random_triangle(&mut r);
        let p = point_in_region(&mut r, &t, |g| matches!(g, Region::Vertex(_)));
        let err = pair_fd_error(p, &t);
        assert!(err <= 1e-6, "vertex region: relative FD error {err:e}");
    }
}

/// The contact constraint's gradient ∇d (distance_gradient) against FD of
/// the distance, in every region; a wrong weight or a sign slip on one
/// corner moves the error to O(1).
#[test]
fn distance_gradient_matches_finite_differences_in_every_region() {
    let mut r = rng(14);
    let regions: [fn(Region) -> bool; 3] = [
        |g| g == Region::Face,
        |g| matches!(g, Region::Edge(..)),
        |g| matches!(g, Region::Vertex(_)),
    ];
    for want in regions {
        for _ in 0..20 {
            let t = random_triangle(&mut r);
            let p = point_in_region(&mut r, &t, want);
            let x = vec![p, t[0], t[1], t[2]];
            let (d, g, _) = distance_gradient(&x[0], [&x[1], &x[2], &x[3]]).expect("d > 0");
            assert!((d - point_triangle_distance(&p, &t[0], &t[1], &t[2])).abs() < 1e-15);
            let dist = |y: &[V3]| point_triangle_distance(&y[0], &y[1], &y[2], &y[3]);
            let err = fd_gradient_error(&x, &g, &dist, DELTA);
            assert!(err <= 1e-6, "relative FD error {err:e}");
            let mut wrong = g;
            wrong[1] = -wrong[1];
            assert!(fd_gradient_error(&x, &wrong, &dist, DELTA) > 1e-2 || g[1].norm() < 1e-3);
        }
    }
    // On the triangle (at a corner, exactly): no direction, no gradient.
    let t = random_triangle(&mut r);
    assert!(distance_gradient(&t[0], [&t[0], &t[1], &t[2]]).is_none());
}

/// Checks the Gauss–Newton factor u of the pair at p: the exact Hessian (FD
/// of the gradient) must equal u uᵀ − k(δ − d)∇²d, with ∇d = u/√k and ∇²d
/// an FD of it, and the gradient must be −√k(δ − d) u. A wrong weight, sign
/// or scale in u fails one of the two.
fn check_gauss_newton(p: V3, t: &[V3; 3]) {
    let x = [p, t[0], t[1], t[2]];
    let u = pair_gauss_newton(&x[0], [&x[1], &x[2], &x[3]], K, DELTA).expect("active");
    let d = point_triangle_distance(&p, &t[0], &t[1], &t[2]);
    let gap = DELTA - d;
    let (_, gp, gt, _) = pair_gradient(&x[0], [&x[1], &x[2], &x[3]], K, DELTA).unwrap();
    for (g, ui) in [gp, gt[0], gt[1], gt[2]].iter().zip(&u) {
        assert!((g + ui * (K.sqrt() * gap)).norm() <= 1e-12 * (1.0 + g.norm()));
    }
    let flat = |y: &[V3; 4], f: &dyn Fn(&[V3; 4]) -> [V3; 4]| -> Vec<f64> {
        f(y).iter().flat_map(|v| [v.x, v.y, v.z]).collect()
    };
    let grad = |y: &[V3; 4]| {
        let (_, gp, gt, _) = pair_gradient(&y[0], [&y[1], &y[2], &y[3]], K, DELTA).unwrap();
        [gp, gt[0], gt[1], gt[2]]
    };
    let grad_d = |y: &[V3; 4]| {
        pair_gauss_newton(&y[0], [&y[1], &y[2], &y[3]], K, DELTA)
            .unwrap()
            .map(|v| v / K.sqrt())
    };
    let h = 1e-6 * DELTA;
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for col in 0..12 {
        let (mut a, mut b) = (x, x);
        a[col / 3][col % 3] += h;
        b[col / 3][col % 3] -= h;
        let he: Vec<f64> = flat(&a, &grad)
            .iter()
            .zip(flat(&b, &grad))
            .map(|(ga, gb)| (ga - gb) / (2.0 * h))
            .collect();
        let hd: Vec<f64> = flat(&a, &grad_d)
            .iter()
            .zip(flat(&b, &grad_d))
            .map(|(ga, gb)| (ga - gb) / (2.0 * h))
            .collect();
        let uc = u[col / 3][col % 3];
        for row in 0..12 {
            let model = u[row / 3][row % 3] * uc - K * gap * hd[row];
            worst = worst.max((he[row] - model).abs());
            scale = scale.max(he[row].abs());
        }
    }
    assert!(
        worst <= 1e-5 * scale,
        "Gauss–Newton split off by {worst:e} (scale {scale:e})"
    );
}

#[test]
fn gauss_newton_factor_is_the_hessian_without_the_curvature_of_d() {
    let mut r = rng(15);
    let regions: [&dyn Fn(Region) -> bool; 3] = [
        &|g| g == Region::Face,
        &|g| matches!(g, Region::Edge(..)),
        &|g| matches!(g, Region::Vertex(_)),
    ];
    for want in regions {
        for _ in 0..10 {
            let t = random_triangle(&mut r);
            let p = point_in_region(&mut r, &t, want);
            check_gauss_newton(p, &t);
        }
    }
    let t = random_triangle(&mut r);
    let c = (t[0] + t[1] + t[2]) / 3.0;
    let n = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
    assert!(pair_gauss_newton(&(c + n * 1.01 * DELTA), [&t[0], &t[1], &t[2]], K, DELTA).is_none());
}

#[test]
fn pair_forces_sum_to_zero_and_push_apart() {
    let mut r = rng(14);
    for _ in 0..200 {
        let t = random_triangle(&mut r);
        let p = point_in_region(&mut r, &t, |_| true);
        let (e, gp, gt, cl) = pair_gradient(&p, [&t[0], &t[1], &t[2]], K, DELTA).unwrap();
        assert!(e > 0.0);
        let sum = gp + gt[0] + gt[1] + gt[2];
        assert!(sum.norm() <= 1e-12 * gp.norm(), "net force {sum:?}");
        // The force on the vertex (−∂E/∂p) points away from the triangle.
        assert!((-gp).dot(&(p - cl.point)) > 0.0);
        // Its magnitude is k(δ − d).
        let d = (p - cl.point).norm();
        assert!((gp.norm() - K * (DELTA - d)).abs() <= 1e-12 * K * DELTA);
    }
}

#[test]
fn zero_energy_and_force_beyond_delta() {
    let a = V3::new(0.0, 0.0, 0.0);
    let b = V3::new(0.1, 0.0, 0.0);
    let c = V3::new(0.0, 0.1, 0.0);
    for p in [
        V3::new(0.02, 0.03, DELTA * (1.0 + 1e-9)), // face region
        V3::new(0.05, -DELTA * (1.0 + 1e-9), 0.0), // edge region
        V3::new(-DELTA * 0.6, -DELTA * 0.8 * (1.0 + 1e-9), 0.0), // vertex region
        V3::new(0.02, 0.03, 5.0 * DELTA),
    ] {
        assert_eq!(pair_energy(&p, [&a, &b, &c], K, DELTA), 0.0);
        assert!(pair_gradient(&p, [&a, &b, &c], K, DELTA).is_none());
    }
    // Just inside δ it is on (and continuous: the energy tends to 0).
    let p = V3::new(0.02, 0.03, DELTA * (1.0 - 1e-3));
    let e = pair_energy(&p, [&a, &b, &c], K, DELTA);
    assert!(e > 0.0 && (e - 0.5 * K * (1e-3 * DELTA).powi(2)).abs() < 1e-15);
}

/// Two parallel strips along x, B `gap` above A (mid-surfaces), B shifted
/// so its vertices do not sit over A's. Returns (mesh, first vertex of B).
fn parallel_strips(gap: f64) -> (ShellMesh, usize) {
    let n = 10;
    let mut mesh = ShellMesh::new();
    let (xa, ma) = straight_rod(n, 1.0, V3::zeros());
    mesh.add_strip(
        RodStrip {
            centreline: &xa,
            m1: &ma,
            width: 0.2,
        },
        &StripOptions::default(),
    )
    .unwrap();
    let (xb, mb) = straight_rod(n, 0.8, V3::new(0.1, 0.013, gap));
    let pb = mesh
        .add_strip(
            RodStrip {
                centreline: &xb,
                m1: &mb,
                width: 0.15,
            },
            &StripOptions::default(),
        )
        .unwrap();
    let off = mesh.panels()[pb].vertex_offset;
    (mesh, off)
}

/// Smallest distance between the mid-surfaces of panel A (vertices < nb)
/// and panel B, vertex–triangle both ways (brute force).
fn mid_surface_gap(x: &[V3], tris: &[[usize; 3]], nb: usize) -> f64 {
    let mut best = f64::INFINITY;
    for t in tris {
        let in_b = t[0] >= nb;
        for (v, p) in x.iter().enumerate() {
            if (v >= nb) != in_b {
                best = best.min(point_triangle_distance(p, &x[t[0]], &x[t[1]], &x[t[2]]));
            }
        }
    }
    best
}

fn contact_model(mesh: &ShellMesh, range: f64) -> ContactModel {
    let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
    ContactModel::new(
        mesh.positions(),
        mesh.triangles(),
        mesh.triangle_panels(),
        &topo,
        true,
    )
    .with_proximity(mesh.positions(), range)
}

#[test]
fn mesh_repulsion_gradient_is_exact_and_balanced() {
    let t = 0.015;
    let (mesh, nb) = parallel_strips(0.5 * t);
    let mut r = rng(21);
    let x: Vec<V3> = mesh
        .positions()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            // a wavy B (and a slightly noisy A), still without crossings
            let dz = if i >= nb {
                0.2 * t * (7.0 * p.x).sin() * (11.0 * p.y).cos()
            } else {
                0.0
            };
            p + V3::new(0.0, 0.0, dz) + random_v3(&mut r, 0.02 * t)
        })
        .collect();
    let mut mesh = mesh;
    mesh.set_positions(&x).unwrap();
    let rep = Repulsion::new(
        mesh.vertex_count(),
        mesh.triangles(),
        mesh.triangle_panels(),
        &[t, t],
        1e6,
        None,
    );
    assert!((rep.delta(0, 1) - 1.1 * t).abs() < 1e-15);
    let mut cm = contact_model(&mesh, 1.5 * rep.max_delta());
    let mut crossings = Vec::new();
    assert_eq!(
        cm.detect(&x, &mut crossings).unwrap(),
        0,
        "strips must not cross"
    );
    let pairs = cm.proximity_pairs().to_vec();
    assert!(!pairs.is_empty());
    // Each candidate once, always between panels.
    let mut sorted = pairs.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), pairs.len(), "duplicate candidates");
    let tp = mesh.triangle_panels();
    assert!(pairs.iter().all(|&(v, t)| (v >= nb) != (tp[t] == 1)));
    // Complete: every active vertex–triangle pair (brute force) is a candidate.
    let tris = mesh.triangles();
    let mut active = 0;
    for (v, p) in x.iter().enumerate() {
        for (ti, tri) in tris.iter().enumerate() {
            if (v >= nb) != (tp[ti] == 1)
                && point_triangle_distance(p, &x[tri[0]], &x[tri[1]], &x[tri[2]]) < rep.delta(0, 1)
            {
                active += 1;
                assert!(
                    sorted.binary_search(&(v, ti)).is_ok(),
                    "missing ({v}, {ti})"
                );
            }
        }
    }
    assert!(active > 50, "only {active} active pairs");

    let mut g = vec![V3::zeros(); x.len()];
    let (e, _) = rep.add_gradient(&x, &pairs, &mut g);
    assert!(e > 0.0);
    assert!((e - rep.energy(&x, &pairs)).abs() <= 1e-12 * e);
    // FD over the vertices of the pairs near δ (the others carry no
    // repulsion, and no FD step can switch their pairs on).
    let near: Vec<(usize, usize)> = pairs
        .iter()
        .copied()
        .filter(|&(v, ti)| {
            let tri = tris[ti];
            point_triangle_distance(&x[v], &x[tri[0]], &x[tri[1]], &x[tri[2]])
                < 1.05 * rep.delta(0, 1)
        })
        .collect();
    let mut ids: Vec<usize> = near
        .iter()
        .flat_map(|&(v, ti)| std::iter::once(v).chain(tris[ti]))
        .collect();
    ids.sort();
    ids.dedup();
    assert!(g
        .iter()
        .enumerate()
        .all(|(i, gi)| ids.binary_search(&i).is_ok() || *gi == V3::zeros()));
    let sub: Vec<V3> = ids.iter().map(|&i| x[i]).collect();
    let gsub: Vec<V3> = ids.iter().map(|&i| g[i]).collect();
    let energy_sub = |y: &[V3]| {
        let mut full = x.clone();
        for (k, &i) in ids.iter().enumerate() {
            full[i] = y[k];
        }
        rep.energy(&full, &near)
    };
    let err = fd_gradient_error(&sub, &gsub, &energy_sub, t);
    assert!(err <= 1e-6, "mesh FD error {err:e}");
    let sum: V3 = g.iter().sum();
    let mag: f64 = g.iter().map(|v| v.norm()).sum();
    assert!(sum.norm() <= 1e-12 * mag, "net force {sum:?} of {mag}");
}

#[test]
fn pairs_near_a_crossing_are_left_to_the_contour_push() {
    // B dips through A in the middle: the vertices there get no repulsion;
    // far from the crossing the repulsion still acts.
    let t = 0.015;
    let (mesh, nb) = parallel_strips(0.5 * t);
    let x: Vec<V3> = mesh
        .positions()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let dip = if i >= nb {
                -2.0 * t * (-((p.x - 0.5) / 0.08).powi(2)).exp()
            } else {
                0.0
            };
            p + V3::new(0.0, 0.0, dip)
        })
        .collect();
    let mut mesh = mesh;
    mesh.set_positions(&x).unwrap();
    let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
    let mut rep = Repulsion::new(
        mesh.vertex_count(),
        mesh.triangles(),
        mesh.triangle_panels(),
        &[t, t],
        1e6,
        None,
    );
    let mut cm = contact_model(&mesh, 1.5 * rep.max_delta());
    let mut crossings = Vec::new();
    assert!(cm.detect(&x, &mut crossings).unwrap() > 0, "must cross");
    let pairs = cm.proximity_pairs().to_vec();
    let mut g0 = vec![V3::zeros(); x.len()];
    let (e0, _) = rep.add_gradient(&x, &pairs, &mut g0);
    rep.set_crossings(&crossings, &topo.edge_triangles);
    let mut g = vec![V3::zeros(); x.len()];
    let (e, _) = rep.add_gradient(&x, &pairs, &mut g);
    assert!(
        e > 0.0 && e < e0,
        "exclusion must remove some but not all: {e} of {e0}"
    );
    let tris = mesh.triangles();
    for c in &crossings {
        for &v in tris[c.triangle].iter().chain([c.p, c.q].iter()) {
            assert_eq!(g[v], V3::zeros(), "vertex {v} of a crossing is repelled");
        }
    }
    // Far from the dip (|x − 0.5| > 0.3) the forces are untouched.
    for (v, p) in x.iter().enumerate() {
        if (p.x - 0.5).abs() > 0.3 {
            assert_eq!(g[v], g0[v]);
        }
    }
}

/// Steps `sim` `steps` times; returns the first step (checked every 10)
/// with the mid-surfaces at least `t` apart, and asserts they stay apart
/// at every later check.
fn steps_until_apart_and_kept(
    sim: &mut Simulation,
    tris: &[[usize; 3]],
    nb: usize,
    t: f64,
    steps: usize,
) -> Option<usize> {
    let mut first = None;
    for s in 1..=steps {
        sim.step().unwrap();
        if s % 10 != 0 && s != steps {
            continue;
        }
        let gap = mid_surface_gap(sim.positions(), tris, nb);
        if first.is_none() && gap >= t {
            first = Some(s);
        }
        if first.is_some() {
            assert!(gap >= t, "step {s}: faces overlap again, gap {gap}");
        }
    }
    first
}

fn strips_sim(gap: f64, t: f64, repulsion: bool, gravity: bool) -> (Simulation, usize) {
    let (mesh, nb) = parallel_strips(gap);
    let opts = SimulationOptions {
        contact: ContactOptions {
            repulsion,
            ..Default::default()
        },
        gravity: gravity.then(|| V3::new(0.0, 0.0, -9.81)),
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, Material::timber(t), opts).unwrap();
    // A clamped at its ends; B free.
    let supports: Vec<usize> = sim.mesh().panels()[0].supports.clone();
    sim.fix_vertices(&supports).unwrap();
    (sim, nb)
}

#[test]
fn parallel_strips_within_their_thickness_relax_until_the_faces_are_apart() {
    let t = 0.015;
    let (mut sim, nb) = strips_sim(0.5 * t, t, true, false);
    let tris = sim.mesh().triangles().to_vec();
    assert!(sim.intersections().is_empty());
    let g0 = mid_surface_gap(sim.positions(), &tris, nb);
    assert!((g0 - 0.5 * t).abs() < 1e-9, "start gap {g0}");
    // The faces come apart within a few steps and stay apart while the
    // clamped strip A (pushed down at first) rings down.
    let first = steps_until_apart_and_kept(&mut sim, &tris, nb, t, 400);
    let gap = mid_surface_gap(sim.positions(), &tris, nb);
    eprintln!(
        "faces apart after {:?} steps; gap {:.3} mm (t = {:.1} mm) after 400",
        first,
        gap * 1e3,
        t * 1e3
    );
    assert!(
        first.is_some_and(|s| s <= 50),
        "faces apart only at {first:?}"
    );
    assert!(sim.intersections().is_empty());
    // B stays over A (pushed up, not through), and not far away.
    let x = sim.positions();
    assert!(x[nb..].iter().all(|p| p.z > 0.0));
    assert!(gap < 3.0 * t, "B flew off: gap {gap}");

    // Control: without the repulsion nothing separates them.
    let (mut off, _) = strips_sim(0.5 * t, t, false, false);
    for _ in 0..100 {
        off.step().unwrap();
    }
    let gap_off = mid_surface_gap(off.positions(), &tris, nb);
    assert!(gap_off < 0.6 * t, "without repulsion gap {gap_off}");
}

#[test]
fn a_strip_resting_on_another_under_gravity_keeps_its_faces_apart() {
    // B (free) lies on A (clamped at its ends) under gravity, starting
    // within A's thickness: it must be lifted, and the faces must stay
    // apart while it falls back onto A (the inertia is mass-scaled, so it
    // falls slowly) and A rings down.
    let t = 0.015;
    let (mut sim, nb) = strips_sim(0.5 * t, t, true, true);
    let tris = sim.mesh().triangles().to_vec();
    let first = steps_until_apart_and_kept(&mut sim, &tris, nb, t, 600);
    assert!(
        first.is_some_and(|s| s <= 50),
        "faces apart only at {first:?}"
    );
    let gap = mid_surface_gap(sim.positions(), &tris, nb);
    eprintln!(
        "gap {:.4} mm (t = {:.1} mm) after 600 steps",
        gap * 1e3,
        t * 1e3
    );
    assert!(sim.intersections().is_empty());
    // B is carried by the repulsion, not fallen through: above A everywhere.
    assert!(sim.positions()[nb..].iter().all(|p| p.z > 0.0));
    assert!(gap < 3.0 * t, "B flew off: gap {gap}");
}

#[test]
fn repulsion_is_off_beyond_delta_and_options_are_checked() {
    let t = 0.015;
    // 1.2 δ apart: the forces with and without repulsion agree exactly.
    let (mut on, _) = strips_sim(1.2 * 1.1 * t, t, true, false);
    let (off, _) = strips_sim(1.2 * 1.1 * t, t, false, false);
    on.detect().unwrap();
    assert!(on.repulsion().is_some() && off.repulsion().is_none());
    assert_eq!(on.repulsion_energy(), 0.0);
    assert_eq!(on.forces(), off.forces());
    // Contact off: no repulsion either.
    let (mesh, _) = parallel_strips(0.5 * t);
    let opts = SimulationOptions {
        contact: ContactOptions {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let sim = Simulation::with_material(mesh.clone(), Material::timber(t), opts).unwrap();
    assert!(sim.repulsion().is_none());
    // Default stiffness: a tenth of the largest elastic vertex bound.
    let sim =
        Simulation::with_material(mesh.clone(), Material::timber(t), Default::default()).unwrap();
    let k = sim.repulsion().unwrap().stiffness();
    assert!((k - 0.1 * sim.default_coupling_stiffness() / 100.0).abs() <= 1e-9 * k);
    for bad in [-1.0, f64::NAN] {
        for margin in [false, true] {
            let mut c = ContactOptions::default();
            if margin {
                c.repulsion_margin = Some(bad);
            } else {
                c.repulsion_stiffness = Some(bad);
            }
            let opts = SimulationOptions {
                contact: c,
                ..Default::default()
            };
            assert!(Simulation::with_material(mesh.clone(), Material::timber(t), opts).is_err());
        }
    }
}
