//! Central finite-difference tests of every energy term's gradient.

mod common;

use common::*;
use shell::energy::gauss::vertex_weights;
use shell::energy::{
    dihedral_angle, dihedral_angle_gradient, AreaEnergy, BendingEnergy, EdgeLengthEnergy,
    EnergyTerm, GaussCurvatureEnergy, MembraneEnergy,
};
use shell::{Coupling, EnergyOptions, Material, ShellEnergy, Topology, V3};

const TOL: f64 = 1e-6;

struct Case {
    rest: Vec<V3>,
    tris: Vec<[usize; 3]>,
    topo: Topology,
    x: Vec<V3>,
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    for (seed, bend, twist, noise) in [
        (1u64, 0.0, 0.0, 0.02),
        (2, 1.5, 0.0, 0.01),
        (3, 0.0, 2.0, 0.01),
        (4, 2.0, -3.0, 0.03),
    ] {
        let mesh = small_strip(3, 1.0, 0.4, 5);
        let mut r = rng(seed);
        let rest = mesh.rest_positions().to_vec();
        let x = deform(&rest, &mut r, bend, twist, noise);
        let topo = Topology::build(rest.len(), mesh.triangles()).unwrap();
        out.push(Case {
            rest,
            tris: mesh.triangles().to_vec(),
            topo,
            x,
        });
    }
    out
}

fn check(term: &dyn EnergyTerm, x: &[V3]) -> f64 {
    let mut g = vec![V3::zeros(); x.len()];
    let e = term.add_gradient(x, &mut g);
    assert!((e - term.energy(x)).abs() <= 1e-12 * e.abs().max(1e-300));
    fd_gradient_error(x, &g, &|y| term.energy(y), 1.0)
}

fn mats(n: usize) -> Vec<Material> {
    vec![Material::timber(0.01); n]
}

#[test]
fn membrane_gradient_matches_finite_differences() {
    for c in cases() {
        let m = MembraneEnergy::new(&c.rest, &c.tris, &mats(c.tris.len())).unwrap();
        let err = check(&m, &c.x);
        assert!(err <= TOL, "membrane FD error {err:e}");
    }
}

#[test]
fn edge_length_gradient_matches_finite_differences() {
    for c in cases() {
        let t = EdgeLengthEnergy::new(&c.rest, &c.topo.edges, 1.0e5).unwrap();
        let err = check(&t, &c.x);
        assert!(err <= TOL, "length FD error {err:e}");
    }
}

#[test]
fn area_gradient_matches_finite_differences() {
    for c in cases() {
        let t = AreaEnergy::new(&c.rest, &c.tris, 1.0e5).unwrap();
        let err = check(&t, &c.x);
        assert!(err <= TOL, "area FD error {err:e}");
    }
}

#[test]
fn bending_gradient_matches_finite_differences() {
    for c in cases() {
        let kb = vec![3.0; c.topo.hinges.len()];
        let t = BendingEnergy::new(
            &c.rest,
            &c.tris,
            &c.topo.hinges,
            &c.topo.hinge_triangles,
            &kb,
        )
        .unwrap();
        let err = check(&t, &c.x);
        assert!(err <= TOL, "bending FD error {err:e}");
    }
}

#[test]
fn bending_gradient_with_curved_rest_state() {
    // Rest state not flat: θ̄ ≠ 0 must be used consistently.
    let mesh = small_strip(3, 1.0, 0.4, 5);
    let mut r = rng(11);
    let rest = deform(mesh.rest_positions(), &mut r, 1.0, 1.0, 0.0);
    let x = deform(mesh.rest_positions(), &mut r, -0.5, 2.0, 0.02);
    let topo = Topology::build(rest.len(), mesh.triangles()).unwrap();
    let kb = vec![1.0; topo.hinges.len()];
    let t = BendingEnergy::new(
        &rest,
        mesh.triangles(),
        &topo.hinges,
        &topo.hinge_triangles,
        &kb,
    )
    .unwrap();
    assert!(t.energy(&rest).abs() < 1e-20);
    let err = check(&t, &x);
    assert!(err <= TOL, "bending (curved rest) FD error {err:e}");
}

#[test]
fn gauss_curvature_gradient_matches_finite_differences() {
    for c in cases() {
        let k = vec![2.0; c.tris.len()];
        let t = GaussCurvatureEnergy::new(&c.rest, &c.tris, &c.topo, &k).unwrap();
        assert!(t.corner_count() > 0);
        let err = check(&t, &c.x);
        assert!(err <= TOL, "gauss FD error {err:e}");
        // A sign slip in one corner's gradient is caught.
        let mut g = vec![V3::zeros(); c.x.len()];
        t.add_gradient(&c.x, &mut g);
        g[4] = -g[4];
        assert!(fd_gradient_error(&c.x, &g, &|y| t.energy(y), 1.0) > TOL);
    }
}

#[test]
fn gauss_curvature_energy_is_the_interior_angle_defect() {
    // E_K = c Σ_{interior v} s_v [(2π − Σθ_v) − (2π − Σθ̄_v)], summed here
    // over every corner of every triangle, including those the term leaves
    // out; the weights s_v account for the panel area.
    let mut r = rng(21);
    let mesh = small_strip(4, 1.0, 0.4, 7);
    let rest = deform(mesh.rest_positions(), &mut r, 0.7, 1.0, 0.01);
    let x = deform(mesh.rest_positions(), &mut r, -1.0, 2.5, 0.02);
    let tris = mesh.triangles();
    let topo = Topology::build(rest.len(), tris).unwrap();
    let (boundary, weight) = vertex_weights(&rest, tris, &topo).unwrap();
    let mut cells = 0.0;
    let mut area = 0.0;
    for t in tris {
        let a = 0.5
            * (rest[t[1]] - rest[t[0]])
                .cross(&(rest[t[2]] - rest[t[0]]))
                .norm();
        area += a;
        cells += t.iter().map(|&v| weight[v] * a / 3.0).sum::<f64>();
    }
    // All but the cells of the panel corners, which have no interior neighbour.
    assert!(
        cells <= area && cells > 0.99 * area,
        "weights cover {cells} of {area}"
    );
    assert!(weight.iter().any(|&s| s > 1.2) && weight.contains(&1.0));
    let angle = |p: &[V3], a: usize, b: usize, c: usize| {
        let (u, v) = (p[b] - p[a], p[c] - p[a]);
        u.cross(&v).norm().atan2(u.dot(&v))
    };
    let mut defect = 0.0;
    for t in tris {
        for k in 0..3 {
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            if !boundary[a] {
                defect -= weight[a] * (angle(&x, a, b, c) - angle(&rest, a, b, c));
            }
        }
    }
    assert!(boundary.iter().any(|&b| !b) && defect.abs() > 1e-3);
    let term = GaussCurvatureEnergy::new(&rest, tris, &topo, &vec![1.5; tris.len()]).unwrap();
    let e = term.energy(&x);
    assert!(
        (e - 1.5 * defect).abs() <= 1e-9 * defect.abs(),
        "{e} vs {}",
        1.5 * defect
    );
}

#[test]
fn total_shell_energy_gradient_with_all_terms() {
    for c in cases() {
        let opts = EnergyOptions {
            length_coefficient: 1.0e6,
            area_coefficient: 1.0e6,
            ..Default::default()
        };
        let e = ShellEnergy::new(&c.rest, &c.tris, &c.topo, &mats(c.tris.len()), &opts).unwrap();
        let mut g = vec![V3::zeros(); c.x.len()];
        let tot = e.add_gradient(&c.x, &mut g).total();
        assert!((tot - e.energy(&c.x).total()).abs() <= 1e-10 * tot);
        let err = fd_gradient_error(&c.x, &g, &|y| e.energy(y).total(), 1.0);
        assert!(err <= TOL, "total FD error {err:e}");
    }
}

#[test]
fn coupling_gradients_match_finite_differences() {
    let mut r = rng(5);
    let x: Vec<V3> = (0..4).map(|_| random_v3(&mut r, 1.0)).collect();
    for c in [
        Coupling::vector(0, 2, V3::new(0.1, -0.2, 0.3)),
        Coupling::distance(1, 3, 0.25),
    ] {
        let mut g = vec![V3::zeros(); 4];
        c.add_gradient(&x, 7.0, &mut g);
        let err = fd_gradient_error(&x, &g, &|y| c.energy(y, 7.0), 1.0);
        assert!(err <= TOL, "coupling FD error {err:e}");
    }
}

#[test]
fn a_wrong_gradient_fails_the_check() {
    // The checker must be able to fail: perturb a correct gradient slightly
    // and drop one hinge vertex's contribution.
    let c = &cases()[3];
    let kb = vec![3.0; c.topo.hinges.len()];
    let t = BendingEnergy::new(
        &c.rest,
        &c.tris,
        &c.topo.hinges,
        &c.topo.hinge_triangles,
        &kb,
    )
    .unwrap();
    let mut g = vec![V3::zeros(); c.x.len()];
    t.add_gradient(&c.x, &mut g);
    let mut scaled = g.clone();
    scaled.iter_mut().for_each(|v| *v *= 1.0 + 1e-4);
    assert!(fd_gradient_error(&c.x, &scaled, &|y| t.energy(y), 1.0) > TOL);
    let mut shifted = g.clone();
    shifted[7] += V3::new(0.0, 0.0, 1e-3 * g[7].norm().max(1e-3));
    assert!(fd_gradient_error(&c.x, &shifted, &|y| t.energy(y), 1.0) > TOL);
    // The membrane without the thickness factor is a wrong term too.
    let m = MembraneEnergy::new(&c.rest, &c.tris, &mats(c.tris.len())).unwrap();
    let thick = MembraneEnergy::new(
        &c.rest,
        &c.tris,
        &vec![Material::timber(0.0101); c.tris.len()],
    )
    .unwrap();
    let mut gm = vec![V3::zeros(); c.x.len()];
    thick.add_gradient(&c.x, &mut gm);
    assert!(fd_gradient_error(&c.x, &gm, &|y| m.energy(y), 1.0) > TOL);
}

fn hinge(phi: f64, eps: &[V3; 4]) -> [V3; 4] {
    // Edge along x; wing 2 in the y>0 half plane of z=0; wing 3 rotated by
    // phi about the x axis from the flat position (y<0).
    let x0 = V3::new(0.0, 0.0, 0.0) + eps[0];
    let x1 = V3::new(1.0, 0.0, 0.0) + eps[1];
    let x2 = V3::new(0.4, 0.8, 0.0) + eps[2];
    let x3 = V3::new(0.6, -0.7 * phi.cos(), -0.7 * phi.sin()) + eps[3];
    [x0, x1, x2, x3]
}

fn dihedral_fd_error(p: &[V3; 4]) -> f64 {
    let (_, g) = dihedral_angle_gradient(&p[0], &p[1], &p[2], &p[3]).unwrap();
    let e = |y: &[V3]| dihedral_angle(&y[0], &y[1], &y[2], &y[3]);
    fd_gradient_error(p, &g, &e, 1e-2)
}

#[test]
fn dihedral_angle_value_and_sign() {
    let z = [V3::zeros(); 4];
    for phi in [-2.5, -1.0, -1e-3, 0.0, 1e-3, 0.7, 2.0, 3.0] {
        let p = hinge(phi, &z);
        let th = dihedral_angle(&p[0], &p[1], &p[2], &p[3]);
        assert!((th.abs() - phi.abs()).abs() < 1e-12, "phi {phi} theta {th}");
        let (tg, _) = dihedral_angle_gradient(&p[0], &p[1], &p[2], &p[3]).unwrap();
        assert_eq!(tg, th);
    }
    // Opposite folds have opposite signs.
    let a = hinge(0.5, &z);
    let b = hinge(-0.5, &z);
    let ta = dihedral_angle(&a[0], &a[1], &a[2], &a[3]);
    let tb = dihedral_angle(&b[0], &b[1], &b[2], &b[3]);
    assert!(ta * tb < 0.0);
}

#[test]
fn dihedral_gradient_near_flat_and_near_folded() {
    let mut r = rng(9);
    for phi in [
        0.0,
        1e-7,
        -1e-6,
        1e-3,
        0.5,
        -1.3,
        3.0,
        -3.0,
        std::f64::consts::PI - 1e-3,
    ] {
        for _ in 0..3 {
            let eps = [
                random_v3(&mut r, 0.05),
                random_v3(&mut r, 0.05),
                random_v3(&mut r, 0.05),
                random_v3(&mut r, 0.05),
            ];
            let p = hinge(phi, &eps);
            let err = dihedral_fd_error(&p);
            assert!(err <= TOL, "dihedral FD error {err:e} at phi {phi}");
        }
    }
}

#[test]
fn dihedral_gradient_is_none_for_degenerate_wings() {
    let p = [
        V3::zeros(),
        V3::new(1.0, 0.0, 0.0),
        V3::new(0.5, 0.0, 0.0),
        V3::new(0.5, -1.0, 0.0),
    ];
    assert!(dihedral_angle_gradient(&p[0], &p[1], &p[2], &p[3]).is_none());
    assert!(dihedral_angle(&p[0], &p[1], &p[2], &p[3]).is_finite());
}
