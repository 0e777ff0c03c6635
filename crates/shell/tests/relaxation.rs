//! Newmark relaxation: equilibrium without contact, and two interpenetrating
//! strips made intersection-free with their order kept.

mod common;

use common::*;
use shell::{
    ContactOptions, Coupling, Material, RodStrip, ShellError, ShellMesh, Simulation,
    SimulationOptions, StripOptions, V3,
};

fn no_contact() -> ContactOptions {
    ContactOptions {
        enabled: false,
        ..Default::default()
    }
}

#[test]
fn relaxation_without_contact_reaches_the_equilibrium_of_the_energies() {
    // A strip whose supports are pushed together: a buckled arch. Start
    // from a noisy arch; the relaxation must end with a residual under the
    // tolerance, and the residual recomputed from scratch must agree.
    let mesh = small_strip(12, 1.0, 0.1, 3);
    let rest = mesh.rest_positions().to_vec();
    let mut r = rng(4);
    let x: Vec<V3> = rest
        .iter()
        .map(|p| {
            let s = p.x;
            V3::new(0.9 * s + 0.05, p.y, 0.25 * (std::f64::consts::PI * s).sin())
                + random_v3(&mut r, 0.003)
        })
        .collect();
    let mut mesh = mesh;
    mesh.set_positions(&x).unwrap();
    let mat = Material::timber(0.01);
    let tol = 1e-3;
    let opts = SimulationOptions {
        contact: no_contact(),
        residual_tolerance: Some(tol),
        displacement_tolerance: Some(1e-9),
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, mat, opts).unwrap();
    sim.fix_supports().unwrap();
    let e0 = sim.energy().total();
    let rep = sim.run(200_000, 0, |_| true).expect("relaxation converges");
    eprintln!(
        "arch relaxed in {} steps, residual {:e}",
        rep.steps, rep.last.residual
    );
    assert!(rep.last.residual <= tol);
    let res = sim.residual();
    assert!(res <= tol, "recomputed residual {res}");
    assert!(sim.energy().total() < e0, "energy must drop");
    // Still an arch (the buckled equilibrium), symmetric about the middle.
    let c = sim.centreline(0).unwrap();
    let mid = c[c.len() / 2];
    assert!(mid.z > 0.1, "arch height {}", mid.z);
    // Support reactions balance the internal forces (no loads): they sum to ~0.
    let total: V3 = sim.reactions().iter().sum();
    assert!(
        total.norm()
            < 1e-6
                * sim
                    .reactions()
                    .iter()
                    .map(|f| f.norm())
                    .sum::<f64>()
                    .max(1.0)
    );
}

#[test]
fn couplings_hold_their_vector_and_distance() {
    let mut mesh = small_strip(6, 0.6, 0.1, 3);
    let (x, m1) = straight_rod(6, 0.6, V3::new(0.0, 0.0, 0.05));
    mesh.add_strip(
        RodStrip {
            centreline: &x,
            m1: &m1,
            width: 0.1,
        },
        &StripOptions::default(),
    )
    .unwrap();
    let a = mesh.centreline_vertex(0, 3).unwrap();
    let b = mesh.centreline_vertex(1, 3).unwrap();
    // Rod vertex 1 ends the clamp (its centreline vertex is a support).
    let c0 = mesh.centreline_vertex(0, 2).unwrap();
    let c1 = mesh.centreline_vertex(1, 2).unwrap();
    let opts = SimulationOptions {
        contact: no_contact(),
        residual_tolerance: Some(1e-4),
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, Material::timber(0.005), opts).unwrap();
    sim.fix_supports().unwrap();
    sim.add_coupling(Coupling::vector(b, a, V3::new(0.0, 0.0, 0.03)))
        .unwrap();
    sim.add_coupling(Coupling::distance(c1, c0, 0.04)).unwrap();
    sim.run(100_000, 0, |_| true).expect("converges");
    let v = sim.coupling_violations();
    // Stiff springs against the panels' bending: violations tiny.
    assert!(v[0] < 2e-4 && v[1] < 2e-4, "violations {v:?}");
}

/// Strip B lies above strip A (both along x, clamped at their ends) with a
/// local twist that makes one of its edges dip 1.8 cm through A in the
/// middle (a tongue). B's rest state is its initial shape, so nothing but
/// the contour push drives it. Lifting the tongue needs far less motion
/// than taking all of B below A.
#[test]
fn interpenetrating_strips_are_separated_with_the_order_kept() {
    let (l, wa, wb, d) = (1.0, 0.3, 0.2, 0.03);
    let n = 20;
    let mut mesh = ShellMesh::new();
    let (xa, ma) = straight_rod(n, l, V3::zeros());
    mesh.add_strip(
        RodStrip {
            centreline: &xa,
            m1: &ma,
            width: wa,
        },
        &StripOptions::default(),
    )
    .unwrap();
    // B, twisted: m1 = (0, cos φ, sin φ), φ = −0.5 sin²(πs/L).
    let xb: Vec<V3> = (0..=n)
        .map(|i| V3::new(l * i as f64 / n as f64, 0.0, d))
        .collect();
    let mb: Vec<V3> = (0..n)
        .map(|j| {
            let s = (j as f64 + 0.5) / n as f64;
            let phi = -0.5 * (std::f64::consts::PI * s).sin().powi(2);
            V3::new(0.0, phi.cos(), phi.sin())
        })
        .collect();
    let mut tmp = ShellMesh::new();
    tmp.add_strip(
        RodStrip {
            centreline: &xb,
            m1: &mb,
            width: wb,
        },
        &StripOptions::default(),
    )
    .unwrap();
    let pb = mesh
        .add_mesh(tmp.positions(), None, tmp.triangles())
        .unwrap();
    let b_off = mesh.panels()[pb].vertex_offset;
    let b_supports: Vec<usize> = tmp.panels()[0].supports.iter().map(|v| v + b_off).collect();
    let na = b_off;

    let opts = SimulationOptions {
        require_rest: false,
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, Material::timber(0.01), opts).unwrap();
    sim.fix_supports().unwrap();
    sim.fix_vertices(&b_supports).unwrap();
    let start = sim.intersections();
    assert!(
        start.len() > 5,
        "must start interpenetrating ({})",
        start.len()
    );
    assert!(start.iter().all(|p| p.panels == [0, 1]));
    let mut reports = 0;
    let rep = sim
        .run(20_000, 50, |_| {
            reports += 1;
            true
        })
        .expect("separated");
    eprintln!(
        "separated after {} steps from {} pairs",
        rep.steps,
        start.len()
    );
    assert_eq!(rep.intersections, 0);
    assert!(sim.intersections().is_empty());
    assert!(reports > 0 || rep.steps < 50);

    // Order: every vertex of B above A's footprint is above A there.
    let checked = common::assert_b_over_a(sim.positions(), sim.mesh().triangles(), na);
    assert!(checked > 50, "only {checked} B vertices over A");
}

#[test]
fn step_limit_gives_an_error_with_the_remaining_pairs_and_keeps_the_geometry() {
    // Two crossing strips with contact pushes disabled cannot separate.
    let mut mesh = ShellMesh::new();
    let (xa, ma) = straight_rod(6, 0.6, V3::zeros());
    mesh.add_strip(
        RodStrip {
            centreline: &xa,
            m1: &ma,
            width: 0.1,
        },
        &StripOptions::default(),
    )
    .unwrap();
    let xb: Vec<V3> = (0..=6)
        .map(|i| V3::new(0.3, -0.3 + 0.1 * i as f64, 0.0))
        .collect();
    let mb = vec![V3::new(0.6, 0.0, 0.8); 6];
    mesh.add_strip(
        RodStrip {
            centreline: &xb,
            m1: &mb,
            width: 0.1,
        },
        &StripOptions::default(),
    )
    .unwrap();
    let opts = SimulationOptions {
        contact: ContactOptions {
            enabled: true,
            h0: Some(0.0),
            ..Default::default()
        },
        require_rest: false,
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, Material::timber(0.01), opts).unwrap();
    sim.fix_supports().unwrap();
    let err = sim.run(30, 0, |_| true).unwrap_err();
    match &err {
        ShellError::NotConverged {
            steps,
            remaining_pairs,
            sites,
            ..
        } => {
            assert_eq!(*steps, 30);
            assert!(*remaining_pairs > 0);
            assert!(!sites.is_empty() && sites[0].panel_a == 0 && sites[0].panel_b == 1);
            let p = sites[0].point;
            assert!((p[0] - 0.3).abs() < 0.06 && p[1].abs() < 0.06, "site {p:?}");
        }
        e => panic!("unexpected {e}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("crossing triangle pair") && msg.contains("panels 0/1"),
        "{msg}"
    );
    assert_eq!(sim.steps(), 30);
    assert_eq!(sim.positions().len(), sim.mesh().vertex_count());
    // A progress callback returning false stops the run early.
    let mut calls = 0;
    let err = sim
        .run(1000, 5, |_| {
            calls += 1;
            false
        })
        .unwrap_err();
    assert_eq!(calls, 1);
    assert!(matches!(err, ShellError::NotConverged { steps: 35, .. }));
}
