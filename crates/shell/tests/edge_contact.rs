//! Edge–edge contact of the static solve: the distance's gradient and
//! Hessian against central differences in every region (interior–interior,
//! one end clamped, end–end, nearly parallel with interior or clamped
//! closest points), a wrong Hessian failing the same check; the assembled
//! constraint curvature Σλ∇²d and the edge–edge repulsion in
//! `Simulation::hessian_values` against differences of their gradients;
//! and which pairs `edge_contact_pairs` keeps.

mod common;

use common::*;
use shell::contact::edge_edge::{
    closest_parameters, distance_gradient, distance_hessian, segment_distance,
};
use shell::{Material, ShellMesh, Simulation, SimulationOptions, V3};

type P3 = [f64; 3];
/// (name, points, whether (s, t) is in the case's region).
type Case = (&'static str, [P3; 4], fn(f64, f64) -> bool);

#[test]
fn edge_edge_derivatives_in_every_region() {
    let th: f64 = 0.05; // near-parallel angle (rad)
    let cases: [Case; 6] = [
        (
            "interior-interior",
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.4, -0.5, 0.2],
                [0.6, 0.5, 0.25],
            ],
            |s, t| s > 0.0 && s < 1.0 && t > 0.0 && t < 1.0,
        ),
        (
            "end of the second edge",
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, 0.3, 0.2],
                [0.6, 1.0, 0.3],
            ],
            |s, t| s > 0.0 && s < 1.0 && t == 0.0,
        ),
        (
            "end of the first edge",
            [
                [0.5, 0.3, 0.2],
                [0.6, 1.0, 0.3],
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
            ],
            |s, t| s == 0.0 && t > 0.0 && t < 1.0,
        ),
        (
            "end-end",
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.3, 0.2, 0.1],
                [2.0, 0.5, 0.4],
            ],
            |s, t| s == 1.0 && t == 0.0,
        ),
        (
            "nearly parallel, interior",
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5 - 0.5 * th.cos(), -0.5 * th.sin(), 0.02],
                [0.5 + 0.5 * th.cos(), 0.5 * th.sin(), 0.02],
            ],
            |s, t| (s - 0.5).abs() < 1e-9 && (t - 0.5).abs() < 1e-9,
        ),
        (
            "nearly parallel, clamped",
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.3, 0.05, 0.02],
                [1.3, 0.05 + th, 0.02],
            ],
            |s, t| s == 1.0 || t == 0.0 || s == 0.0 || t == 1.0,
        ),
    ];
    let mut r = rng(5);
    for (name, x0, region) in cases {
        // a small rotation-free perturbation that keeps the region
        let x: [P3; 4] = std::array::from_fn(|i| {
            let v = random_v3(&mut r, 1e-4);
            [x0[i][0] + v.x, x0[i][1] + v.y, x0[i][2] + v.z]
        });
        let (s, t) = closest_parameters(&x0);
        assert!(region(s, t), "{name}: s = {s}, t = {t}");
        let h = distance_hessian(&x).unwrap();
        let (eg, eh) = edge_edge_fd_errors(&x, &h);
        assert!(eg <= 1e-6, "{name}: gradient error {eg:e}");
        assert!(eh <= 1e-5, "{name}: Hessian error {eh:e}");
        // a wrong Hessian (one off-diagonal block's sign flipped) fails
        let mut bad = h;
        for (i, j) in (0..3).flat_map(|i| (6..9).map(move |j| (i, j))) {
            bad[i][j] = -h[i][j];
            bad[j][i] = -h[j][i];
        }
        let (_, ebad) = edge_edge_fd_errors(&x, &bad);
        if h[0..3]
            .iter()
            .flat_map(|row| &row[6..9])
            .any(|v| v.abs() > 1e-3)
        {
            assert!(ebad > 1e-2, "{name}: a flipped block passed ({ebad:e})");
        }
    }
    // Exactly parallel, overlapping: d is the lines' distance and the
    // gradient moves it correctly under a translation along the normal.
    let x = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.2, 0.0, 0.03],
        [1.2, 0.0, 0.03],
    ];
    let (d, g) = distance_gradient(&x).unwrap();
    assert!((d - 0.03).abs() < 1e-15);
    let up: f64 = g[2].iter().zip(&g[3]).map(|(a, b)| a + b).sum::<f64>();
    assert!((up - 1.0).abs() < 1e-12 && g[0][2] + g[1][2] == -1.0);
}

/// Strip A along x in the plane y = 0 (width along z), strip B along y in
/// x = 0, B's lower boundary `gap0` above A's upper one: they cross boundary
/// to boundary.
fn x_crossing(gap0: f64) -> Simulation {
    let n = 10;
    let w = 0.1;
    let up = vec![V3::new(0.0, 0.0, 1.0); n];
    let s = |i: usize| -0.55 + i as f64 / n as f64;
    let a: Vec<V3> = (0..=n).map(|i| V3::new(s(i), 0.0, -w / 2.0)).collect();
    let b: Vec<V3> = (0..=n)
        .map(|i| V3::new(0.0, s(i), gap0 + w / 2.0))
        .collect();
    let mut mesh = ShellMesh::new();
    for c in [&a, &b] {
        let m = rod_strip(c, &up, w, 3);
        mesh.add_mesh(m.positions(), None, m.triangles()).unwrap();
    }
    let mut sim =
        Simulation::with_material(mesh, Material::timber(0.01), SimulationOptions::default())
            .unwrap();
    sim.refresh_contact().unwrap();
    sim
}

#[test]
fn edge_constraint_curvature_and_edge_repulsion_in_the_simulation_hessian() {
    let mut sim = x_crossing(0.005);
    let reach = 2.0 * sim.mean_edge_length();
    let pairs: Vec<(usize, usize)> = sim
        .edge_contact_pairs(&[0.01, 0.01], reach, false)
        .unwrap()
        .iter()
        .map(|p| (p.edges[0], p.edges[1]))
        .collect();
    assert!(!pairs.is_empty());
    let mut r = rng(9);
    let x: Vec<V3> = sim
        .positions()
        .iter()
        .map(|p| p + random_v3(&mut r, 5e-4))
        .collect();
    sim.set_positions(&x).unwrap();
    sim.refresh_contact().unwrap();
    let lambda: Vec<f64> = (0..pairs.len()).map(|i| 1.0 + 0.1 * i as f64).collect();
    let s = sim.hessian_structure(&[], &pairs).unwrap();
    let mut values = vec![0.0; s.nnz()];
    let sim_ref = &sim;
    // Σ λ∇d over the edge pairs
    let cgrad = |y: &[V3], lam: &[f64]| {
        let mut g = vec![V3::zeros(); y.len()];
        for (p, l) in sim_ref
            .edge_pair_distances(y, &pairs)
            .unwrap()
            .iter()
            .zip(lam)
        {
            for (v, gv) in p.vertices.iter().zip(p.gradient) {
                g[*v] += gv * *l;
            }
        }
        g
    };
    let check = |h: &[Vec<f64>], grad: &dyn Fn(&[V3]) -> Vec<V3>| {
        let mut best = f64::INFINITY;
        let hn: f64 = h.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        for k in 5..8 {
            let step = 10f64.powi(-k);
            let mut e = 0.0;
            for j in 0..3 * x.len() {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[j / 3][j % 3] += step;
                xm[j / 3][j % 3] -= step;
                let (gp, gm) = (grad(&xp), grad(&xm));
                for i in 0..3 * x.len() {
                    let fd = (gp[i / 3][i % 3] - gm[i / 3][i % 3]) / (2.0 * step);
                    e += (fd - h[i][j]).powi(2);
                }
            }
            best = best.min(e.sqrt() / hn);
        }
        best
    };
    sim.hessian_values(&x, &s, 0.0, &[], &pairs, &lambda, true, &mut values)
        .unwrap();
    let err = check(&s.to_dense(&values), &|y| cgrad(y, &lambda));
    assert!(err <= 1e-5, "edge constraint curvature error {err:e}");
    let flipped: Vec<f64> = lambda.iter().map(|l| -l).collect();
    sim.hessian_values(&x, &s, 0.0, &[], &pairs, &flipped, true, &mut values)
        .unwrap();
    assert!(check(&s.to_dense(&values), &|y| cgrad(y, &lambda)) > 1.0);
    // The edge–edge repulsion (active: the edges are 5 mm apart, δ = 11 mm):
    // its energy's gradient and Hessian, through the simulation's potential.
    sim.set_edge_repulsion(&pairs).unwrap();
    assert!(sim.repulsion_energy() > 0.0);
    let s = sim.hessian_structure(&[], &[]).unwrap();
    let mut values = vec![0.0; s.nnz()];
    sim.hessian_values(&x, &s, 1.0, &[], &[], &[], true, &mut values)
        .unwrap();
    let full = s.to_dense(&values);
    let mut bare = sim.clone();
    bare.set_edge_repulsion(&[]).unwrap();
    let mut v0 = vec![0.0; s.nnz()];
    bare.hessian_values(&x, &s, 1.0, &[], &[], &[], true, &mut v0)
        .unwrap();
    let diff: Vec<Vec<f64>> = full
        .iter()
        .zip(s.to_dense(&v0))
        .map(|(a, b)| a.iter().zip(b).map(|(p, q)| p - q).collect())
        .collect();
    let (sr, br) = (&sim, &bare);
    let rgrad = |y: &[V3]| -> Vec<V3> {
        let (f1, f0) = (sr.forces_at(y), br.forces_at(y));
        f0.iter().zip(f1).map(|(a, b)| a - b).collect()
    };
    let err = check(&diff, &rgrad);
    assert!(err <= 1e-5, "edge repulsion Hessian error {err:e}");
    // and its energy is the potential's difference, its gradient −forces'
    let e = sim.potential_at(&x) - bare.potential_at(&x);
    assert!(
        (e - (sim.repulsion_energy() - bare.repulsion_energy())).abs() <= 1e-12 * e.abs().max(1.0)
    );
}

#[test]
fn edge_contact_pairs_keep_crossing_boundary_edges_only() {
    let sim = x_crossing(0.015);
    let reach = 2.0 * sim.mean_edge_length();
    let pairs = sim.edge_contact_pairs(&[0.01, 0.01], reach, false).unwrap();
    assert!(!pairs.is_empty());
    let topo = sim.topology();
    let x = sim.positions();
    for p in &pairs {
        for e in p.edges {
            assert_eq!(
                topo.edge_triangles[e][1],
                shell::mesh::NO_TRIANGLE,
                "not a boundary edge"
            );
        }
        assert!((p.gap - 0.01).abs() < 1e-15);
        let [a0, a1] = topo.edges[p.edges[0]];
        let [b0, b1] = topo.edges[p.edges[1]];
        let y = [a0, a1, b0, b1].map(|i| [x[i].x, x[i].y, x[i].z]);
        assert!(segment_distance(&y) < reach);
    }
    // the crossing pair (A's upper edge over x = 0, B's lower over y = 0)
    let crossing = pairs.iter().any(|p| {
        let [a0, a1] = topo.edges[p.edges[0]];
        let [b0, b1] = topo.edges[p.edges[1]];
        let y = [a0, a1, b0, b1].map(|i| [x[i].x, x[i].y, x[i].z]);
        (segment_distance(&y) - 0.015).abs() < 1e-9
    });
    assert!(crossing);
    assert!(sim.edge_contact_pairs(&[0.01], reach, false).is_err());
    assert!(sim
        .edge_contact_pairs(&[0.01, 0.01], f64::NAN, false)
        .is_err());
}
