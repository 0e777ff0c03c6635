//! Exact Hessians of every term against central differences of its
//! analytic gradient, at random non-flat configurations; and that a dropped
//! term or a wrong sign fails the same check.

mod common;

use common::*;
use rand::Rng;
use shell::contact::point_triangle::{distance_gradient, distance_hessian};
use shell::contact::repulsion::{pair_gradient, pair_hessian};
use shell::energy::{EnergyTerm, GaussCurvatureEnergy};
use shell::{
    Coupling, EnergyOptions, HessianStructure, Material, RodStrip, ShellEnergy, ShellMesh,
    Simulation, SimulationOptions, StripOptions, Topology, V3,
};

const TOL: f64 = 1e-6;

/// Best relative Frobenius error, over a sweep of steps, between the dense
/// Hessian `h` (3n × 3n) and central differences of `grad` at `x`, over the
/// rows `rows` (all if empty).
#[allow(clippy::needless_range_loop)]
fn fd_hessian_error(x: &[V3], h: &[Vec<f64>], grad: &dyn Fn(&[V3]) -> Vec<V3>, scale: f64) -> f64 {
    let m = 3 * x.len();
    let hn: f64 = h.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    assert!(hn > 0.0, "zero Hessian: nothing to check");
    let mut best = f64::INFINITY;
    for k in 3..7 {
        let step = scale * 10f64.powi(-k);
        let mut err2 = 0.0;
        let mut xp = x.to_vec();
        for j in 0..m {
            let (v, d) = (j / 3, j % 3);
            let orig = xp[v][d];
            xp[v][d] = orig + step;
            let gp = grad(&xp);
            xp[v][d] = orig - step;
            let gm = grad(&xp);
            xp[v][d] = orig;
            for i in 0..m {
                let fd = (gp[i / 3][i % 3] - gm[i / 3][i % 3]) / (2.0 * step);
                err2 += (fd - h[i][j]).powi(2);
            }
        }
        best = best.min(err2.sqrt() / hn);
    }
    best
}

struct Case {
    rest: Vec<V3>,
    tris: Vec<[usize; 3]>,
    topo: Topology,
    x: Vec<V3>,
}

fn cases() -> Vec<Case> {
    [
        (1u64, 0.5, 0.0, 0.02),
        (2, 1.5, 0.8, 0.01),
        (4, 2.0, -3.0, 0.03),
    ]
    .into_iter()
    .map(|(seed, bend, twist, noise)| {
        let mesh = small_strip(3, 1.0, 0.4, 5);
        let mut r = rng(seed);
        let rest = mesh.rest_positions().to_vec();
        let x = deform(&rest, &mut r, bend, twist, noise);
        let topo = Topology::build(rest.len(), mesh.triangles()).unwrap();
        Case {
            rest,
            tris: mesh.triangles().to_vec(),
            topo,
            x,
        }
    })
    .collect()
}

fn raw(x: &[V3]) -> Vec<[f64; 3]> {
    x.iter().map(|v| [v.x, v.y, v.z]).collect()
}

/// Dense Hessian of one term through its structure.
fn term_hessian(t: &dyn EnergyTerm, x: &[V3]) -> Vec<Vec<f64>> {
    let mut st: Vec<Vec<usize>> = Vec::new();
    t.stencils(&mut |s| st.push(s.to_vec()));
    let s = HessianStructure::new(x.len(), st.iter().map(|v| &v[..])).unwrap();
    let mut values = vec![0.0; s.nnz()];
    t.add_hessian_raw(&raw(x), &s, &mut values);
    s.to_dense(&values)
}

fn term_grad(t: &dyn EnergyTerm) -> impl Fn(&[V3]) -> Vec<V3> + '_ {
    move |y: &[V3]| {
        let mut g = vec![V3::zeros(); y.len()];
        t.add_gradient(y, &mut g);
        g
    }
}

fn all_terms(c: &Case) -> ShellEnergy {
    let opts = EnergyOptions {
        length_coefficient: 1.0e6,
        area_coefficient: 1.0e6,
        ..Default::default()
    };
    let mats = vec![Material::timber(0.01); c.tris.len()];
    ShellEnergy::new(&c.rest, &c.tris, &c.topo, &mats, &opts).unwrap()
}

#[test]
fn every_elastic_term_hessian_matches_differences_of_its_gradient() {
    for c in cases() {
        let e = all_terms(&c);
        // bending comes with cover_free_edges applied (ShellEnergy::new).
        let terms: [(&str, &dyn EnergyTerm); 5] = [
            ("membrane", e.membrane.as_ref().unwrap()),
            ("length", e.length.as_ref().unwrap()),
            ("area", e.area.as_ref().unwrap()),
            ("bending", e.bending.as_ref().unwrap()),
            ("gauss", e.gauss.as_ref().unwrap()),
        ];
        for (name, t) in terms {
            let h = term_hessian(t, &c.x);
            let err = fd_hessian_error(&c.x, &h, &term_grad(t), 1.0);
            assert!(err <= TOL, "{name}: relative FD error {err:e}");
        }
    }
}

#[test]
fn gauss_term_with_weighted_corners_matches() {
    // Uneven coefficients so that no corner drops out.
    for c in cases() {
        let k: Vec<f64> = (0..c.tris.len()).map(|t| 1.0 + t as f64 * 0.1).collect();
        let t = GaussCurvatureEnergy::new(&c.rest, &c.tris, &c.topo, &k).unwrap();
        let h = term_hessian(&t, &c.x);
        let err = fd_hessian_error(&c.x, &h, &term_grad(&t), 1.0);
        assert!(err <= TOL, "gauss: relative FD error {err:e}");
    }
}

#[test]
fn the_total_hessian_fails_with_a_term_dropped_or_a_sign_flipped() {
    let c = &cases()[1];
    let e = all_terms(c);
    let mut st: Vec<Vec<usize>> = Vec::new();
    e.stencils(&mut |s| st.push(s.to_vec()));
    let s = HessianStructure::new(c.x.len(), st.iter().map(|v| &v[..])).unwrap();
    let grad = |y: &[V3]| {
        let mut g = vec![V3::zeros(); y.len()];
        e.add_gradient(y, &mut g);
        g
    };
    let mut full = vec![0.0; s.nnz()];
    e.add_hessian_raw(&raw(&c.x), &s, &mut full);
    let ok = fd_hessian_error(&c.x, &s.to_dense(&full), &grad, 1.0);
    assert!(ok <= TOL, "total: {ok:e}");
    // Without the bending term (small next to the membrane, yet caught).
    let mut part = vec![0.0; s.nnz()];
    for t in [
        e.membrane.as_ref().map(|t| t as &dyn EnergyTerm),
        e.length.as_ref().map(|t| t as &dyn EnergyTerm),
        e.area.as_ref().map(|t| t as &dyn EnergyTerm),
        e.gauss.as_ref().map(|t| t as &dyn EnergyTerm),
    ]
    .into_iter()
    .flatten()
    {
        t.add_hessian_raw(&raw(&c.x), &s, &mut part);
    }
    let dropped = fd_hessian_error(&c.x, &s.to_dense(&part), &grad, 1.0);
    assert!(dropped > 100.0 * TOL, "bending dropped: {dropped:e}");
    // One wrong-signed slot.
    let k = full
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap()
        .0;
    full[k] = -full[k];
    assert!(fd_hessian_error(&c.x, &s.to_dense(&full), &grad, 1.0) > 1e-3);
}

/// Couplings of vertices and of weighted points (places along mesh edges,
/// a vertex shared by both points) against differences of their gradients;
/// the same Hessian without its off-diagonal blocks (the weights' cross
/// terms), or with a wrong-signed weight, fails.
#[test]
fn coupling_hessians_match() {
    use shell::{CouplingKind, Point};
    let mut r = rng(5);
    let v = V3::new(0.1, -0.2, 0.05);
    let points = [
        (Point::vertex(0), Point::vertex(1)),
        (Point::between(0, 1, 0.3), Point::between(2, 3, 0.8)),
        (Point::between(0, 1, 0.6), Point::vertex(2)),
        (Point::between(0, 1, 0.25), Point::between(1, 2, 0.5)),
    ];
    for (a, b) in points {
        for kind in [CouplingKind::Vector(v), CouplingKind::Distance(0.3)] {
            let c = Coupling::new(a, b, kind);
            let x: Vec<V3> = (0..4).map(|_| random_v3(&mut r, 0.5)).collect();
            let k = 7.0;
            let ids = c.stencil();
            let hs = c.hessian(&x, k).unwrap();
            // Scatter the stencil's Hessian to all four vertices.
            let mut h = vec![vec![0.0; 12]; 12];
            let mut cross_dropped = vec![vec![0.0; 12]; 12];
            for (p, &i) in ids.iter().enumerate() {
                for (q, &j) in ids.iter().enumerate() {
                    for u in 0..3 {
                        for w in 0..3 {
                            h[3 * i + u][3 * j + w] = hs[3 * p + u][3 * q + w];
                            if i == j || ids.len() == 2 {
                                cross_dropped[3 * i + u][3 * j + w] = hs[3 * p + u][3 * q + w];
                            }
                        }
                    }
                }
            }
            let grad = |y: &[V3]| {
                let mut g = vec![V3::zeros(); 4];
                c.add_gradient(y, k, &mut g);
                g
            };
            let err = fd_hessian_error(&x, &h, &grad, 1.0);
            assert!(err <= TOL, "{c:?}: {err:e}");
            // The assembled path (HessianStructure) gives the same matrix.
            let s = HessianStructure::new(4, std::iter::once(&ids[..])).unwrap();
            let mut values = vec![0.0; s.nnz()];
            assert!(c.add_hessian(&x, k, &s, &mut values));
            let err = fd_hessian_error(&x, &s.to_dense(&values), &grad, 1.0);
            assert!(err <= TOL, "{c:?} assembled: {err:e}");
            if ids.len() > 2 {
                let bad = fd_hessian_error(&x, &cross_dropped, &grad, 1.0);
                assert!(
                    bad > 1e-2,
                    "{c:?}: cross terms dropped still pass ({bad:e})"
                );
            }
        }
    }
    // A wrong sign on the b side's weight (p_a + p_b instead of p_a − p_b).
    let c = Coupling::new(
        Point::between(0, 1, 0.3),
        Point::between(2, 3, 0.8),
        CouplingKind::Vector(v),
    );
    let wrong = Coupling::new(
        Point::between(0, 1, 0.3),
        Point {
            ids: [2, 3],
            weights: [-0.2, -0.8],
        },
        CouplingKind::Vector(v),
    );
    let x: Vec<V3> = (0..4).map(|_| random_v3(&mut r, 0.5)).collect();
    let s = HessianStructure::new(4, std::iter::once(&c.stencil()[..])).unwrap();
    let mut values = vec![0.0; s.nnz()];
    assert!(wrong.add_hessian(&x, 7.0, &s, &mut values));
    let grad = |y: &[V3]| {
        let mut g = vec![V3::zeros(); 4];
        c.add_gradient(y, 7.0, &mut g);
        g
    };
    assert!(fd_hessian_error(&x, &s.to_dense(&values), &grad, 1.0) > 1e-2);
}

fn random_pair(r: &mut Rng64) -> Vec<V3> {
    loop {
        let t = [random_v3(r, 0.1), random_v3(r, 0.1), random_v3(r, 0.1)];
        let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
        if n.norm() < 4e-3 {
            continue;
        }
        let p = (t[0] + t[1] + t[2]) / 3.0
            + V3::new(
                r.gen_range(-0.15..0.15),
                r.gen_range(-0.15..0.15),
                r.gen_range(-0.15..0.15),
            ) * 0.5
            + n.normalize() * r.gen_range(0.005..0.02);
        return vec![p, t[0], t[1], t[2]];
    }
}

fn dense12(h: &[[f64; 12]; 12]) -> Vec<Vec<f64>> {
    h.iter().map(|r| r.to_vec()).collect()
}

#[test]
fn distance_and_repulsion_hessians_match_in_every_region() {
    let mut r = rng(9);
    let mut regions = std::collections::HashSet::new();
    let mut curved = 0;
    for _ in 0..60 {
        let x = random_pair(&mut r);
        let cl = shell::contact::repulsion::closest_point_triangle(&x[0], &x[1], &x[2], &x[3]);
        regions.insert(format!("{:?}", cl.region).chars().next().unwrap());
        let rx: [[f64; 3]; 4] = std::array::from_fn(|i| [x[i].x, x[i].y, x[i].z]);
        let h = distance_hessian(&rx).unwrap();
        let grad = |y: &[V3]| {
            let ry: [[f64; 3]; 4] = std::array::from_fn(|i| [y[i].x, y[i].y, y[i].z]);
            distance_gradient(&ry)
                .unwrap()
                .1
                .iter()
                .map(|g| V3::new(g[0], g[1], g[2]))
                .collect()
        };
        let err = fd_hessian_error(&x, &dense12(&h), &grad, 0.01);
        assert!(err <= 1e-5, "{:?}: ∇²d error {err:e}", cl.region);
        // Repulsion pair with δ beyond d: full Hessian matches, Gauss–Newton
        // (no curvature) does not.
        let (k, delta) = (3.0, 0.5);
        let hp = pair_hessian(&x[0], [&x[1], &x[2], &x[3]], k, delta, true).unwrap();
        let pgrad = |y: &[V3]| {
            let (_, gp, gt, _) = pair_gradient(&y[0], [&y[1], &y[2], &y[3]], k, delta).unwrap();
            vec![gp, gt[0], gt[1], gt[2]]
        };
        let err = fd_hessian_error(&x, &dense12(&hp), &pgrad, 0.01);
        assert!(err <= 1e-5, "{:?}: repulsion error {err:e}", cl.region);
        let gn = pair_hessian(&x[0], [&x[1], &x[2], &x[3]], k, delta, false).unwrap();
        if fd_hessian_error(&x, &dense12(&gn), &pgrad, 0.01) > 1e-2 {
            curved += 1;
        }
    }
    assert_eq!(regions.len(), 3, "regions sampled: {regions:?}");
    assert!(curved > 30, "the curvature part matters in {curved} of 60");
}

/// The simulation's assembled Hessian (elastic + couplings + repulsion +
/// constraint curvature) against differences of its forces.
#[test]
fn simulation_hessian_matches_differences_of_the_forces() {
    let n = 10;
    let mut mesh = ShellMesh::new();
    let (xa, ma) = straight_rod(n, 1.0, V3::zeros());
    fn strip<'a>(x: &'a [V3], m: &'a [V3], w: f64) -> RodStrip<'a> {
        RodStrip {
            centreline: x,
            m1: m,
            width: w,
        }
    }
    mesh.add_strip(strip(&xa, &ma, 0.2), &StripOptions::default())
        .unwrap();
    let (xb, mb) = straight_rod(n, 0.8, V3::new(0.1, 0.013, 0.006));
    mesh.add_strip(strip(&xb, &mb, 0.15), &StripOptions::default())
        .unwrap();
    let nb = mesh.panels()[1].vertex_offset;
    let mut sim =
        Simulation::with_material(mesh, Material::timber(0.01), SimulationOptions::default())
            .unwrap();
    let supports = sim.mesh().panels()[0].supports.clone();
    sim.fix_vertices(&supports).unwrap();
    sim.add_coupling(Coupling::distance(3, nb + 4, 0.02))
        .unwrap();
    sim.add_coupling(Coupling::vector(7, nb + 8, V3::new(0.0, 0.0, -0.01)))
        .unwrap();
    // A coupling of two places along mesh edges.
    sim.add_coupling(Coupling::new(
        shell::Point::between(12, 13, 0.35),
        shell::Point::between(nb + 11, nb + 12, 0.6),
        shell::CouplingKind::Vector(V3::new(0.0, 0.01, -0.012)),
    ))
    .unwrap();
    let mut r = rng(3);
    // A smooth sag (the same on both strips, so the gap stays) plus noise.
    let x: Vec<V3> = sim
        .positions()
        .iter()
        .map(|p| {
            p + V3::new(0.0, 0.0, 0.05 * (3.0 * p.x).sin() + 0.02 * p.y * p.x)
                + random_v3(&mut r, 4e-4)
        })
        .collect();
    sim.set_positions(&x).unwrap();
    assert_eq!(sim.refresh_contact().unwrap(), 0);
    let active = sim.active_repulsion_pairs();
    assert!(!active.is_empty(), "the strips should be in contact");
    let constraints: Vec<(usize, usize)> = active.iter().take(5).copied().collect();
    let lambda: Vec<f64> = (0..constraints.len()).map(|i| 10.0 + i as f64).collect();
    let s = sim.hessian_structure(&constraints, &[]).unwrap();
    let mut values = vec![0.0; s.nnz()];
    let dropped = sim
        .hessian_values(&x, &s, 1.0, &constraints, &[], &lambda, true, &mut values)
        .unwrap();
    assert_eq!(dropped, 0);
    // Free rows only: forces are zero on fixed vertices.
    let fixed = sim.fixed().to_vec();
    let mut h = s.to_dense(&values);
    for (i, row) in h.iter_mut().enumerate() {
        if fixed[i / 3] {
            row.iter_mut().for_each(|v| *v = 0.0);
        }
    }
    let sim_ref = &sim;
    let grad = |y: &[V3]| {
        // −forces + Σ λ ∇d on free rows.
        let mut g: Vec<V3> = sim_ref.forces_at(y).iter().map(|f| -f).collect();
        let pd = sim_ref.pair_distances(y, &constraints).unwrap();
        for (p, l) in pd.iter().zip(&lambda) {
            for (v, gv) in p.vertices.iter().zip(p.gradient) {
                if !fixed[*v] {
                    g[*v] += gv * *l;
                }
            }
        }
        g
    };
    let err = fd_hessian_error(&x, &h, &grad, 1e-3);
    assert!(err <= TOL, "simulation Hessian error {err:e}");
    // The constraint part alone (obj_factor 0) against differences of
    // Σ λ∇d, and with the multipliers' sign flipped it fails.
    let cgrad = |y: &[V3]| {
        let mut g = vec![V3::zeros(); y.len()];
        for (p, l) in sim_ref
            .pair_distances(y, &constraints)
            .unwrap()
            .iter()
            .zip(&lambda)
        {
            for (v, gv) in p.vertices.iter().zip(p.gradient) {
                g[*v] += gv * *l;
            }
        }
        g
    };
    sim.hessian_values(&x, &s, 0.0, &constraints, &[], &lambda, true, &mut values)
        .unwrap();
    let hc = s.to_dense(&values);
    let err = fd_hessian_error(&x, &hc, &cgrad, 1e-3);
    assert!(err <= TOL, "constraint curvature error {err:e}");
    let flipped: Vec<f64> = lambda.iter().map(|l| -l).collect();
    sim.hessian_values(&x, &s, 0.0, &constraints, &[], &flipped, true, &mut values)
        .unwrap();
    assert!(fd_hessian_error(&x, &s.to_dense(&values), &cgrad, 1e-3) > 1.0);
}

/// A coupling held in the over panel's frame: its gradient against
/// differences of its energy and its Hessian against differences of its
/// gradient (directly and assembled), at random configurations, with the
/// points sharing the frame's vertices or not; the Hessian without the
/// frame's across vertices fails.
#[test]
fn framed_coupling_derivatives_match() {
    use shell::{CouplingKind, Point};
    let mut r = rng(11);
    let cases = [
        // a on the frame's own edge P–Q, b elsewhere
        (
            Point::between(0, 1, 0.3),
            Point::between(4, 5, 0.6),
            [0, 1, 2, 3],
        ),
        // a at a vertex of the frame, b at one vertex
        (Point::vertex(1), Point::vertex(6), [0, 1, 2, 3]),
        // frame apart from both points
        (
            Point::between(4, 5, 0.5),
            Point::between(6, 7, 0.2),
            [0, 1, 2, 3],
        ),
    ];
    for (a, b, frame) in cases {
        for _ in 0..4 {
            let x: Vec<V3> = (0..8).map(|_| random_v3(&mut r, 0.5)).collect();
            let v = V3::new(0.05, -0.1, 0.2);
            let c = Coupling::framed(a, b, v, frame, &x).unwrap();
            // evaluated away from where it was made (it holds there: E = 0)
            let y: Vec<V3> = x.iter().map(|p| p + random_v3(&mut r, 0.1)).collect();
            let k = 7.0;
            let energy = |z: &[V3]| c.energy(z, k);
            let grad = |z: &[V3]| {
                let mut g = vec![V3::zeros(); 8];
                c.add_gradient(z, k, &mut g);
                g
            };
            let g = grad(&y);
            let err = fd_gradient_error(&y, &g, &energy, 1.0);
            assert!(err <= TOL, "{c:?} gradient: {err:e}");
            let ids = c.stencil();
            let hs = c.hessian(&y, k).unwrap();
            let mut h = vec![vec![0.0; 24]; 24];
            let mut no_across = vec![vec![0.0; 24]; 24];
            for (p, &i) in ids.iter().enumerate() {
                for (q, &j) in ids.iter().enumerate() {
                    for u in 0..3 {
                        for w in 0..3 {
                            h[3 * i + u][3 * j + w] = hs[3 * p + u][3 * q + w];
                            if ![2, 3].contains(&i) && ![2, 3].contains(&j) {
                                no_across[3 * i + u][3 * j + w] = hs[3 * p + u][3 * q + w];
                            }
                        }
                    }
                }
            }
            let err = fd_hessian_error(&y, &h, &grad, 1.0);
            assert!(err <= TOL, "{c:?} Hessian: {err:e}");
            let s = HessianStructure::new(8, std::iter::once(&ids[..])).unwrap();
            let mut values = vec![0.0; s.nnz()];
            assert!(c.add_hessian(&y, k, &s, &mut values));
            let err = fd_hessian_error(&y, &s.to_dense(&values), &grad, 1.0);
            assert!(err <= TOL, "{c:?} assembled: {err:e}");
            let bad = fd_hessian_error(&y, &no_across, &grad, 1.0);
            assert!(
                bad > 1e-2,
                "{c:?}: the frame's across vertices dropped still pass ({bad:e})"
            );
            // a world vector's gradient is not this energy's
            let fixed = Coupling::new(a, b, CouplingKind::Vector(v));
            let mut gw = vec![V3::zeros(); 8];
            fixed.add_gradient(&y, k, &mut gw);
            assert!(fd_gradient_error(&y, &gw, &energy, 1.0) > 1e-2);
        }
    }
}

/// Made where it holds, a framed coupling still holds after the whole
/// configuration turns rigidly (its offset turns with the panel); a fixed
/// world vector does not.
#[test]
fn a_framed_coupling_turns_with_its_panel() {
    use shell::{CouplingKind, Point};
    let mut r = rng(12);
    let x: Vec<V3> = (0..8).map(|_| random_v3(&mut r, 0.5)).collect();
    let (a, b) = (Point::between(0, 1, 0.4), Point::between(4, 5, 0.7));
    let v = a.at(&x) - b.at(&x);
    let framed = Coupling::framed(a, b, v, [0, 1, 2, 3], &x).unwrap();
    let fixed = Coupling::new(a, b, CouplingKind::Vector(v));
    assert!(framed.energy(&x, 1.0) <= 1e-28 && fixed.energy(&x, 1.0) <= 1e-28);
    let turn = nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 1.1);
    let y: Vec<V3> = x
        .iter()
        .map(|p| turn * p + V3::new(1.0, 2.0, -0.5))
        .collect();
    assert!(framed.violation(&y) <= 1e-13, "{}", framed.violation(&y));
    assert!(fixed.violation(&y) > 0.05 * v.norm());
    // a frame whose vertices span no plane is refused
    let flat = vec![V3::zeros(); 8];
    assert!(Coupling::framed(a, b, v, [0, 1, 2, 3], &flat).is_err());
    assert!(Coupling::framed(a, b, v, [0, 1, 2, 9], &x).is_err());
}
