//! The edge–edge mollifier and the mollified edge–edge contact terms:
//! m(c(x)) and c = |e_a × e_b|² against central differences at random
//! configurations inside and outside the threshold ε, a Hessian missing
//! either of its terms failing the same check; the mollified barrier
//! m·κb(d − ξ) and the mollified edge repulsion m·½k(δ − d)² (gradient
//! against differences of the energy, Hessian against differences of the
//! gradient) at near-parallel edges, where the mollifier acts, and at
//! crossing ones, each product-rule term shown to be needed; and a sweep of
//! two strips' angle through the former near-parallel rule's threshold: the
//! simulation's contact energy and gradient continuous there, the old rule's
//! jumping.

mod common;

use common::*;
use rand::Rng;
use shell::contact::barrier::{
    edge_pair_energy, edge_pair_gradient, edge_pair_hessian, pair_energy, pair_gradient,
    pair_hessian, BarrierParams, PairKind,
};
use shell::contact::edge_edge::segment_distance;
use shell::contact::edge_repulsion::EdgeRepulsion;
use shell::contact::mollifier::{self, cross_derivatives, cross_squared, scalar, threshold};
use shell::hessian::HessianStructure;
use shell::{Material, ShellMesh, Simulation, SimulationOptions, V3};

type P3 = [f64; 3];
type H12 = [[f64; 12]; 12];
/// Edge pairs with their mollifier threshold ε.
type Cases = Vec<([P3; 4], f64)>;

const PARAMS: BarrierParams = BarrierParams {
    offset: 0.01,
    width: 0.002,
    stiffness: 3.0e5,
};

fn r3(v: V3) -> P3 {
    [v.x, v.y, v.z]
}

fn flat(g: &[P3; 4]) -> [f64; 12] {
    std::array::from_fn(|i| g[i / 3][i % 3])
}

/// Two edges (lengths 0.04–0.08 m) at angle θ (sin θ = `sine`) whose closest
/// points are interior, `dist` apart along their common normal.
fn edges_at(rng: &mut Rng64, sine: f64, dist: f64) -> [P3; 4] {
    let dir_a = (V3::new(1.0, 0.0, 0.0) + random_v3(rng, 0.3)).normalize();
    let q = dir_a.cross(&random_v3(rng, 1.0)).normalize();
    let cosine = (1.0 - sine * sine).sqrt();
    let dir_b = dir_a * cosine + q * sine;
    let n = dir_a.cross(&dir_b).normalize();
    let (la, lb): (f64, f64) = (rng.gen_range(0.04..0.08), rng.gen_range(0.04..0.08));
    let (s, t): (f64, f64) = (rng.gen_range(0.3..0.7), rng.gen_range(0.3..0.7));
    let a0 = random_v3(rng, 0.02);
    let ca = a0 + dir_a * (la * s);
    let cb = ca + n * dist;
    let b0 = cb - dir_b * (lb * t);
    [r3(a0), r3(a0 + dir_a * la), r3(b0), r3(b0 + dir_b * lb)]
}

/// Random rest lengths within ±3 % of the current ones: ε of the pair.
fn rest_threshold(rng: &mut Rng64, x: &[P3; 4]) -> f64 {
    let mut rest = *x;
    for p in &mut rest[1..] {
        for v in p.iter_mut() {
            *v += rng.gen_range(-1e-3..1e-3);
        }
    }
    threshold(&rest)
}

/// Near-parallel configurations (the mollifier active: c/ε ∈ (0.02, 0.8))
/// and crossing ones (m = 1), each in the barrier's range, with ε.
fn cases() -> (Cases, Cases) {
    let mut rng = rng(11);
    let mut inside = Vec::new();
    let mut outside = Vec::new();
    while inside.len() < 12 {
        let sine: f64 = rng.gen_range(0.005..0.028);
        let u: f64 = rng.gen_range(0.1..0.9);
        let x = edges_at(&mut rng, sine, PARAMS.offset + u * PARAMS.width);
        let eps = rest_threshold(&mut rng, &x);
        let r = cross_squared(&x) / eps;
        if r > 0.02 && r < 0.8 {
            inside.push((x, eps));
        }
    }
    for _ in 0..6 {
        let sine: f64 = rng.gen_range(0.1..1.0);
        let u: f64 = rng.gen_range(0.1..0.9);
        let x = edges_at(&mut rng, sine, PARAMS.offset + u * PARAMS.width);
        let eps = rest_threshold(&mut rng, &x);
        assert!(cross_squared(&x) > eps);
        outside.push((x, eps));
    }
    (inside, outside)
}

fn outer(a: &[f64; 12], b: &[f64; 12], s: f64) -> H12 {
    std::array::from_fn(|i| std::array::from_fn(|j| s * a[i] * b[j]))
}

fn add(a: &H12, b: &H12, s: f64) -> H12 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] + s * b[i][j]))
}

#[test]
fn mollifier_function_is_c1_at_the_threshold() {
    let eps = 2.5e-9;
    assert_eq!(scalar(0.0, eps).0, 0.0);
    assert_eq!(scalar(eps, eps), (1.0, 0.0, 0.0));
    assert_eq!(scalar(3.0 * eps, eps), (1.0, 0.0, 0.0));
    let below = scalar(eps * (1.0 - 1e-9), eps);
    assert!((below.0 - 1.0).abs() < 1e-15 && below.1.abs() < 1e-8 / eps);
    for &r in &[0.01, 0.2, 0.5, 0.9] {
        let c = r * eps;
        let (m, dm, ddm) = scalar(c, eps);
        assert!(m > 0.0 && m < 1.0 && dm > 0.0 && ddm < 0.0);
        let h = 1e-6 * eps;
        let fd1 = (scalar(c + h, eps).0 - scalar(c - h, eps).0) / (2.0 * h);
        let fd2 = (scalar(c + h, eps).1 - scalar(c - h, eps).1) / (2.0 * h);
        assert!((fd1 - dm).abs() <= 1e-7 * dm, "m' {dm} vs {fd1}");
        assert!((fd2 - ddm).abs() <= 1e-6 * ddm.abs(), "m'' {ddm} vs {fd2}");
    }
}

#[test]
fn cross_product_norm_and_mollifier_match_central_differences() {
    let (inside, outside) = cases();
    for (x, eps) in inside.iter().chain(&outside) {
        // c itself (every configuration)
        let (c, gc, hc) = cross_derivatives(x);
        let cross = {
            let (a, b) = (
                V3::from(x[1]) - V3::from(x[0]),
                V3::from(x[3]) - V3::from(x[2]),
            );
            a.cross(&b).norm_squared()
        };
        assert!((c - cross).abs() <= 1e-12 * cross.max(1e-30), "{c} {cross}");
        let (eg, eh) = stencil_fd_errors(&cross_squared, &|y| cross_derivatives(y).1, x, &hc, 4..9);
        assert!(eg < 1e-6 && eh < 1e-6, "c: {eg:.2e} {eh:.2e}");
        assert!(gc.iter().any(|v| v.abs() > 0.0));
        // m(c(x))
        let (m, gm, hm) = mollifier::hessian(x, *eps);
        assert_eq!(m, mollifier::value(x, *eps));
        assert_eq!(gm, mollifier::gradient(x, *eps).1);
        let (eg, eh) = stencil_fd_errors(
            &|y| mollifier::value(y, *eps),
            &|y| mollifier::gradient(y, *eps).1,
            x,
            &hm,
            4..9,
        );
        if cross_squared(x) < *eps {
            assert!(m < 1.0);
            assert!(eg < 1e-6, "m gradient error {eg:.2e}");
            assert!(eh < 1e-5, "m Hessian error {eh:.2e}");
        } else {
            // outside ε: m = 1, exactly flat
            assert_eq!(m, 1.0);
            assert!(gm.iter().chain(hm.iter().flatten()).all(|v| *v == 0.0));
            assert!(eg < 1e-12 && eh < 1e-12);
        }
    }
}

#[test]
fn a_mollifier_hessian_missing_a_term_fails_the_check() {
    // ∇²m = m''∇c∇cᵀ + m'∇²c: each part alone fails, as does a flipped block
    let (inside, _) = cases();
    for (x, eps) in &inside {
        let (c, gc, hc) = cross_derivatives(x);
        let (_, dm, ddm) = scalar(c, *eps);
        let first = outer(&gc, &gc, ddm);
        let second = add(&[[0.0; 12]; 12], &hc, dm);
        let mut flipped = mollifier::hessian(x, *eps).2;
        for (i, j) in (0..3).flat_map(|i| (6..9).map(move |j| (i, j))) {
            flipped[i][j] = -flipped[i][j];
            flipped[j][i] = -flipped[j][i];
        }
        for (name, wrong) in [
            ("m''∇c∇cᵀ only", first),
            ("m'∇²c only", second),
            ("flipped", flipped),
        ] {
            let (_, eh) = stencil_fd_errors(
                &|y| mollifier::value(y, *eps),
                &|y| mollifier::gradient(y, *eps).1,
                x,
                &wrong,
                4..9,
            );
            assert!(eh > 1e-3, "{name} passed ({eh:.2e})");
        }
    }
}

fn barrier_fd(x: &[P3; 4], eps: f64, h: &H12) -> (f64, f64) {
    stencil_fd_errors(
        &|y| edge_pair_energy(y, &PARAMS, eps),
        &|y| flat(&edge_pair_gradient(y, &PARAMS, eps).unwrap().1),
        x,
        h,
        5..10,
    )
}

#[test]
fn mollified_edge_barrier_matches_central_differences() {
    let (inside, outside) = cases();
    for (x, eps) in inside.iter().chain(&outside) {
        let h = edge_pair_hessian(x, &PARAMS, *eps).expect("in range");
        let (eg, eh) = barrier_fd(x, *eps, &h);
        assert!(
            eg < 1e-6,
            "gradient error {eg:.2e} (c/ε {:.3})",
            cross_squared(x) / eps
        );
        assert!(
            eh < 1e-5,
            "Hessian error {eh:.2e} (c/ε {:.3})",
            cross_squared(x) / eps
        );
        let raw = pair_energy(PairKind::EdgeEdge, x, &PARAMS);
        let m = mollifier::value(x, *eps);
        assert!((edge_pair_energy(x, &PARAMS, *eps) - m * raw).abs() <= 1e-15 * raw);
        if m == 1.0 {
            // outside ε the mollified term is the barrier itself
            assert_eq!(h, pair_hessian(PairKind::EdgeEdge, x, &PARAMS).unwrap());
        }
    }
    // inside the offset: infinite whatever m is (the CCD never goes there)
    let parallel = |z: f64| -> [P3; 4] {
        [
            [0.0, 0.0, 0.0],
            [0.06, 0.0, 0.0],
            [0.01, 0.0, z],
            [0.07, 0.0, z],
        ]
    };
    let x = parallel(0.5 * PARAMS.offset);
    assert!(edge_pair_energy(&x, &PARAMS, 1e-9).is_infinite());
    assert!(edge_pair_gradient(&x, &PARAMS, 1e-9).is_none());
    // exactly parallel: m = 0, the energy and gradient vanish, the Hessian is finite
    let x = parallel(PARAMS.offset + 0.5 * PARAMS.width);
    let eps = threshold(&x);
    assert!(pair_energy(PairKind::EdgeEdge, &x, &PARAMS) > 0.0);
    assert_eq!(edge_pair_energy(&x, &PARAMS, eps), 0.0);
    let (e, g) = edge_pair_gradient(&x, &PARAMS, eps).unwrap();
    assert_eq!(e, 0.0);
    assert!(flat(&g).iter().all(|v| v.abs() < 1e-9 * PARAMS.stiffness));
    let h = edge_pair_hessian(&x, &PARAMS, eps).unwrap();
    assert!(h.iter().flatten().all(|v| v.is_finite()));
}

#[test]
fn a_mollified_barrier_hessian_missing_a_product_term_fails() {
    // m∇²b + ∇m∇bᵀ + ∇b∇mᵀ + b∇²m without the cross terms, without b∇²m,
    // and the barrier's own Hessian unmollified
    let (inside, _) = cases();
    for (x, eps) in &inside {
        let h = edge_pair_hessian(x, &PARAMS, *eps).unwrap();
        let (b, gb) = pair_gradient(PairKind::EdgeEdge, x, &PARAMS).unwrap();
        let gb = flat(&gb);
        let (_, gm, hm) = mollifier::hessian(x, *eps);
        let no_cross = add(
            &add(&h, &outer(&gm, &gb, 1.0), -1.0),
            &outer(&gb, &gm, 1.0),
            -1.0,
        );
        let no_curv = add(&h, &hm, -b);
        let bare = pair_hessian(PairKind::EdgeEdge, x, &PARAMS).unwrap();
        for (name, wrong) in [
            ("no cross terms", no_cross),
            ("no b∇²m", no_curv),
            ("unmollified", bare),
        ] {
            let (_, eh) = barrier_fd(x, *eps, &wrong);
            assert!(
                eh > 1e-3,
                "{name} passed ({eh:.2e}, c/ε {:.3})",
                cross_squared(x) / eps
            );
        }
    }
}

#[test]
fn mollified_edge_repulsion_matches_central_differences() {
    let delta = PARAMS.offset + PARAMS.width;
    let k = 3.0e5;
    let (inside, outside) = cases();
    let s = HessianStructure::new(4, std::iter::once(&[0usize, 1, 2, 3][..])).unwrap();
    for (x, _) in inside.iter().chain(&outside) {
        // ε from rest positions: the current ones
        let rest: Vec<V3> = x.iter().map(|p| V3::from(*p)).collect();
        let rep = EdgeRepulsion::new(k, vec![([0, 1, 2, 3], delta)], &rest);
        let v3 = |y: &[P3; 4]| -> Vec<V3> { y.iter().map(|p| V3::from(*p)).collect() };
        let energy = |y: &[P3; 4]| rep.energy(&v3(y));
        let grad = |y: &[P3; 4]| -> [f64; 12] {
            let mut g = vec![V3::zeros(); 4];
            rep.add_gradient(&v3(y), &mut g);
            std::array::from_fn(|i| g[i / 3][i % 3])
        };
        let mut values = vec![0.0; s.nnz()];
        assert_eq!(rep.add_hessian(x, true, &s, &mut values), 0);
        let dense = s.to_dense(&values);
        let h: H12 = std::array::from_fn(|i| std::array::from_fn(|j| dense[i][j]));
        let (eg, eh) = stencil_fd_errors(&energy, &grad, x, &h, 5..10);
        assert!(eg < 1e-6 && eh < 1e-5, "repulsion: {eg:.2e} {eh:.2e}");
        let d = segment_distance(x);
        let m = mollifier::value(x, threshold(x));
        let e = 0.5 * k * (delta - d).powi(2);
        assert!((energy(x) - m * e).abs() <= 1e-12 * e);
        if m < 1.0 {
            // the unmollified Hessian (k∇d∇dᵀ − k(δ − d)∇²d) fails
            let mut bare = vec![0.0; s.nnz()];
            EdgeRepulsion::new(k, vec![([0, 1, 2, 3], delta)], &[V3::zeros(); 4])
                .add_hessian(x, true, &s, &mut bare);
            let dense = s.to_dense(&bare);
            let hb: H12 = std::array::from_fn(|i| std::array::from_fn(|j| dense[i][j]));
            assert!(stencil_fd_errors(&energy, &grad, x, &hb, 5..10).1 > 1e-3);
        }
    }
}

/// Strip A along x in the plane y = 0 (width along z, top boundary at
/// z = 0), strip B above it, its bottom boundary 10.25 mm above A's top one
/// and turned by `theta` about the vertical axis: their boundary edges are
/// nearly parallel, in the barrier's range (gap 10 mm, d̂ 0.5 mm) where they
/// cross in plan.
fn turned_strips(theta: f64) -> Simulation {
    let n = 10;
    let w = 0.1;
    let up = vec![V3::new(0.0, 0.0, 1.0); n];
    let s = |i: usize| -0.55 + i as f64 / n as f64;
    let a: Vec<V3> = (0..=n)
        .map(|i| V3::new(s(i) + 0.05, 0.0, -w / 2.0))
        .collect();
    let (c, sn) = (theta.cos(), theta.sin());
    let b: Vec<V3> = (0..=n)
        .map(|i| V3::new(s(i) * c, s(i) * sn, 0.01025 + w / 2.0))
        .collect();
    let mut mesh = ShellMesh::new();
    for line in [&a, &b] {
        let m = rod_strip(line, &up, w, 3);
        mesh.add_mesh(m.positions(), Some(m.rest_positions()), m.triangles())
            .unwrap();
    }
    let mut sim =
        Simulation::with_material(mesh, Material::timber(0.01), SimulationOptions::default())
            .unwrap();
    sim.refresh_contact().unwrap();
    sim.release_all();
    sim
}

/// The former rule: the pair was left out for sin θ < 0.15·g/L.
fn old_rule_drops(p: &[P3; 4], gap: f64) -> bool {
    let (a, b) = (
        V3::from(p[1]) - V3::from(p[0]),
        V3::from(p[3]) - V3::from(p[2]),
    );
    a.cross(&b).norm() / (a.norm() * b.norm()) < 0.15 * gap / a.norm().max(b.norm())
}

/// At angle θ: the potential (contact set up as the Newton solve does: pair
/// list from `edge_contact_pairs` at θ, edge repulsion and barrier over it),
/// its gradient, and the edge–edge barrier energy under the former rule.
fn contact_at(theta: f64) -> (f64, Vec<V3>, f64) {
    let mut sim = turned_strips(theta);
    let gap = 0.01;
    let reach = 2.0 * sim.mean_edge_length();
    let list = sim.edge_contact_pairs(&[gap, gap], reach, false).unwrap();
    let pairs: Vec<(usize, usize)> = list.iter().map(|p| (p.edges[0], p.edges[1])).collect();
    sim.set_edge_repulsion(&pairs).unwrap();
    sim.set_barrier(&[gap, gap], 0.05, None, &pairs).unwrap();
    let x = sim.positions().to_vec();
    let topo = sim.topology();
    let params = BarrierParams {
        offset: gap,
        width: 0.05 * gap,
        stiffness: sim.barrier().unwrap().stiffness(),
    };
    let mut old = 0.0;
    for p in &list {
        let [a0, a1] = topo.edges[p.edges[0]];
        let [b0, b1] = topo.edges[p.edges[1]];
        let y = [a0, a1, b0, b1].map(|i| r3(x[i]));
        if !old_rule_drops(&y, gap) {
            old += pair_energy(PairKind::EdgeEdge, &y, &params);
        }
    }
    let g = sim.forces().iter().map(|f| -f).collect();
    (sim.potential(), g, old)
}

#[test]
fn contact_energy_and_gradient_are_continuous_through_the_former_threshold() {
    // the old rule's angle for these edges (g = 10 mm, L their length)
    let sim = turned_strips(0.01);
    let x = sim.positions();
    let topo = sim.topology();
    let list = sim
        .edge_contact_pairs(&[0.01, 0.01], 2.0 * sim.mean_edge_length(), false)
        .unwrap();
    assert!(!list.is_empty());
    let len = |e: usize| (x[topo.edges[e][1]] - x[topo.edges[e][0]]).norm();
    let l = list
        .iter()
        .map(|p| len(p.edges[0]).max(len(p.edges[1])))
        .fold(0.0, f64::max);
    let theta0 = (0.15 * 0.01 / l).asin();
    assert!(
        theta0.sin() < mollifier::THRESHOLD_FACTOR.sqrt(),
        "mollifier not active there"
    );
    let jump = |h: f64| {
        let (e0, g0, o0) = contact_at(theta0 - h);
        let (e1, g1, o1) = contact_at(theta0 + h);
        let dg = g0
            .iter()
            .zip(&g1)
            .map(|(a, b)| (a - b).norm_squared())
            .sum::<f64>()
            .sqrt();
        let gn = g1.iter().map(|v| v.norm_squared()).sum::<f64>().sqrt();
        ((e1 - e0).abs(), dg, gn, (o1 - o0).abs(), o0.max(o1))
    };
    let (de_a, dg_a, gn, do_a, old_scale) = jump(1e-4);
    let (de_b, dg_b, _, do_b, _) = jump(1e-5);
    let (e, _, _) = contact_at(theta0);
    assert!(
        e > 0.0 && gn > 0.0 && old_scale > 0.0,
        "no contact: {e} {gn} {old_scale}"
    );
    // the edge pairs are in the list and in range: the mollified barrier acts there
    // mollified: the differences shrink with the step (continuous energy and gradient)
    assert!(
        de_b < 0.2 * de_a.max(1e-300) || de_b <= 1e-12 * e,
        "energy {de_a:e} → {de_b:e}"
    );
    assert!(
        dg_b < 0.2 * dg_a || dg_b <= 1e-9 * gn,
        "gradient {dg_a:e} → {dg_b:e}"
    );
    assert!(dg_b <= 1e-3 * gn, "gradient jump {dg_b:e} of {gn:e}");
    // the former rule: a finite jump that does not shrink with the step
    assert!(
        do_a > 0.1 * old_scale && do_b > 0.1 * old_scale,
        "old {do_a:e} {do_b:e}"
    );
    assert!(do_b > 0.5 * do_a);
}
