//! The order push: two strips coupled at their middles, B over A, B inclined
//! across A so that it passes through A's whole width. The contour (a line
//! across B's width) keeps its length under small relative translations, so
//! the contour push alone has nothing to follow; the coupling says B is over
//! A there, and the order push parts them that way round.

mod common;

use shell::{
    ContactOptions, Coupling, CouplingKind, Material, Point, RodStrip, ShellMesh, Simulation,
    SimulationOptions, StripOptions, V3,
};

/// (mesh, coupling): A along x in z = 0, B along y turned by `incline` about
/// x, its middle `offset` above A's; both 1.2 m long, 0.2 m wide.
fn inclined_crossing(incline: f64, offset: f64) -> (ShellMesh, Coupling) {
    let (n, l, w) = (24, 1.2, 0.2);
    let line = |dir: V3, mid: V3| -> Vec<V3> {
        (0..=n)
            .map(|i| mid + dir * (l * (i as f64 / n as f64 - 0.5)))
            .collect()
    };
    let xa = line(V3::new(1.0, 0.0, 0.0), V3::zeros());
    let xb = line(
        V3::new(0.0, incline.cos(), incline.sin()),
        V3::new(0.0, 0.0, offset),
    );
    let mut mesh = ShellMesh::new();
    for (x, m1) in [(&xa, V3::new(0.0, 1.0, 0.0)), (&xb, V3::new(1.0, 0.0, 0.0))] {
        mesh.add_strip(
            RodStrip {
                centreline: x,
                m1: &vec![m1; n],
                width: w,
            },
            &StripOptions::default(),
        )
        .unwrap();
    }
    let middle = |k: usize| {
        let c = &mesh.panels()[k].centreline;
        Point::vertex(c[c.len() / 2])
    };
    let (a, b) = (middle(0), middle(1));
    let v = b.at(mesh.positions()) - a.at(mesh.positions());
    let coupling = Coupling {
        a: b,
        b: a,
        kind: CouplingKind::Vector(v),
        stiffness: None,
    };
    (mesh, coupling)
}

fn relax(order_push: bool, steps: usize) -> (Simulation, usize) {
    let (mesh, coupling) = inclined_crossing(0.5, 0.03);
    let opts = SimulationOptions {
        contact: ContactOptions {
            order_push,
            ..Default::default()
        },
        require_rest: false,
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, Material::timber(0.01), opts).unwrap();
    sim.fix_supports().unwrap();
    sim.add_coupling(coupling).unwrap();
    let start = sim.intersections().len();
    let _ = sim.run(steps, 0, |_| true);
    (sim, start)
}

#[test]
fn a_strip_through_the_others_width_at_a_coupling_is_parted_in_the_couplings_order() {
    let (sim, start) = relax(true, 4000);
    assert!(start > 5, "must start through each other ({start} pairs)");
    assert!(
        sim.intersections().is_empty(),
        "{} pairs left after {} steps",
        sim.intersections().len(),
        sim.steps()
    );
    let first_b = sim.mesh().panels()[1].vertex_offset;
    assert!(common::assert_b_over_a(sim.positions(), sim.mesh().triangles(), first_b) > 20);
    eprintln!("parted after {} steps from {start} pairs", sim.steps());
}

#[test]
fn without_the_order_push_the_contour_push_alone_does_not_part_them() {
    // The reason for the order push: the same relaxation, same budget.
    let (sim, start) = relax(false, 4000);
    let left = sim.intersections().len();
    eprintln!("{left} of {start} pairs left after {} steps", sim.steps());
    assert!(left > 0, "the contour push alone parted them");
}

#[test]
fn the_order_push_moves_the_wrong_side_vertex_towards_the_couplings_side_and_sums_to_zero() {
    use shell::contact::order_push::{add_order_push, OrderSite};
    use shell::contact::EdgeHit;
    use shell::Crossing;
    // Triangle 0 (panel 1) in z = 0, normal +z; edge 3→4 (panel 0) through it.
    let x = vec![
        V3::new(0.0, 0.0, 0.0),
        V3::new(1.0, 0.0, 0.0),
        V3::new(0.0, 1.0, 0.0),
        V3::new(0.2, 0.2, -0.1),
        V3::new(0.2, 0.2, 0.3),
    ];
    let tris = [[0, 1, 2]];
    let tri_panel = [1];
    let vertex_panel = [1, 1, 1, 0, 0];
    let c = Crossing {
        edge: 0,
        p: 3,
        q: 4,
        triangle: 0,
        hit: EdgeHit {
            t: 0.25,
            bary: [0.6, 0.2, 0.2],
            point: V3::new(0.2, 0.2, 0.0),
        },
    };
    for (vector, wrong) in [(V3::new(0.0, 0.0, 0.03), 3), (V3::new(0.0, 0.0, -0.03), 4)] {
        // panel 0 over (vector > 0) or under panel 1, coupled at the crossing
        let site = OrderSite {
            panels: [0, 1],
            a: Point::vertex(3),
            b: Point::vertex(0),
            vector,
            radius: 1.0,
        };
        let mut push = vec![V3::zeros(); 5];
        assert!(add_order_push(
            &x,
            &tris,
            &tri_panel,
            &vertex_panel,
            &[site],
            &c,
            &mut push
        ));
        let side = vector.z.signum();
        assert!(
            (push[wrong] - V3::new(0.0, 0.0, side)).norm() < 1e-15,
            "{push:?}"
        );
        let other = 7 - wrong;
        assert_eq!(push[other], V3::zeros());
        let total: V3 = push.iter().sum();
        assert!(total.norm() < 1e-15);
        assert!(push[0].z * side < 0.0, "the triangle goes the other way");
        // the same site with its points given the other way round
        let swapped = OrderSite {
            panels: [1, 0],
            a: site.b,
            b: site.a,
            vector: -vector,
            ..site
        };
        let mut again = vec![V3::zeros(); 5];
        add_order_push(
            &x,
            &tris,
            &tri_panel,
            &vertex_panel,
            &[swapped],
            &c,
            &mut again,
        );
        assert_eq!(push, again);
        // out of the site's reach: nothing
        let far = OrderSite {
            radius: 0.1,
            ..site
        };
        let mut none = vec![V3::zeros(); 5];
        assert!(!add_order_push(
            &x,
            &tris,
            &tri_panel,
            &vertex_panel,
            &[far],
            &c,
            &mut none
        ));
    }
}
