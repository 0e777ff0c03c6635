//! Bad input gives errors with useful messages, never panics or NaN; and
//! the section stiffnesses against hand computation.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use rod::{RodError, RodSpec, Stiffness, System, TorsionModel};

fn straight(n: usize) -> RodSpec {
    RodSpec {
        positions: (0..=n).map(|i| [0.5 * i as f64, 0.0, 0.0]).collect(),
        theta: vec![0.0; n],
        directors: vec![[0.0, 1.0, 0.0]; n],
        rest_lengths: vec![0.5; n],
        stiffness: stiff(1.0, 1.0, 1.0, 1.0),
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: None,
    }
}

fn add_err(spec: RodSpec) -> (RodError, String) {
    let mut sys = System::new();
    sys.add_rod(straight(4)).unwrap();
    let e = sys.add_rod(spec).unwrap_err();
    assert_eq!(sys.n_rods(), 1, "a rejected rod must not be added");
    let m = e.to_string();
    assert!(m.contains("rod 1"), "message should name the rod: {m}");
    (e, m)
}

#[test]
fn spec_errors() {
    let (e, m) = add_err(straight(2));
    assert_eq!(e, RodError::TooFewEdges { rod: 1, edges: 2 });
    assert!(m.contains("at least 3 edges"), "{m}");

    let mut s = straight(4);
    s.theta.pop();
    let (_, m) = add_err(s);
    assert!(m.contains("`theta` has 3 entries, expected 4"), "{m}");
    for field in [
        "directors",
        "rest_lengths",
        "rest_curvature",
        "rest_twist",
        "vertex_loads",
        "reference_twist",
    ] {
        let mut s = straight(4);
        match field {
            "directors" => s.directors.push([1.0, 0.0, 0.0]),
            "rest_lengths" => s.rest_lengths.pop().map(|_| ()).unwrap(),
            "rest_curvature" => s.rest_curvature = Some(vec![[0.0; 4]; 4]),
            "rest_twist" => s.rest_twist = Some(vec![0.0; 2]),
            "vertex_loads" => s.vertex_loads = Some(vec![[0.0; 3]; 4]),
            _ => s.reference_twist = Some(vec![0.0; 5]),
        }
        let (_, m) = add_err(s);
        assert!(m.contains(field), "{m}");
    }

    let mut s = straight(4);
    s.positions[2][1] = f64::NAN;
    let (_, m) = add_err(s);
    assert!(
        m.contains("positions") && m.contains("entry 2") && m.contains("not finite"),
        "{m}"
    );
    let mut s = straight(4);
    s.theta[3] = f64::INFINITY;
    let (_, m) = add_err(s);
    assert!(m.contains("theta") && m.contains("entry 3"), "{m}");

    let mut s = straight(4);
    s.positions[3] = s.positions[2];
    let (e, m) = add_err(s);
    assert!(matches!(
        e,
        RodError::ZeroLengthEdge {
            rod: 1,
            edge: 2,
            ..
        }
    ));
    assert!(m.contains("edge 2 has zero length"), "{m}");

    let mut s = straight(4);
    s.rest_lengths[1] = 0.0;
    let (_, m) = add_err(s);
    assert!(m.contains("rest length of edge 1"), "{m}");

    let mut s = straight(4);
    s.directors[2] = [-3.0, 1e-10, 0.0];
    let (e, m) = add_err(s);
    assert_eq!(e, RodError::DirectorParallelToTangent { rod: 1, edge: 2 });
    assert!(m.contains("edge 2") && m.contains("parallel"), "{m}");
    let mut s = straight(4);
    s.directors[0] = [0.0; 3];
    let (_, m) = add_err(s);
    assert!(m.contains("edge 0") && m.contains("parallel"), "{m}");

    let mut s = straight(4);
    s.stiffness.beta = -1.0;
    let (_, m) = add_err(s);
    assert!(m.contains("beta"), "{m}");
}

fn sys2() -> (System, Vec<f64>) {
    let mut sys = System::new();
    sys.add_rod(straight(4)).unwrap();
    sys.add_rod(straight(5)).unwrap();
    let x = sys.initial_x();
    (sys, x)
}

fn all_evaluations_fail(sys: &System, x: &[f64]) -> Vec<String> {
    let mut g = vec![0.0; sys.n_vars()];
    let mut msgs = vec![
        sys.energy(x).unwrap_err().to_string(),
        sys.energy_gradient(x, &mut g).unwrap_err().to_string(),
        sys.rod_energy(x, 1).unwrap_err().to_string(),
        sys.frames(x, 1).unwrap_err().to_string(),
    ];
    msgs.dedup();
    msgs
}

#[test]
fn nan_variable_is_an_error_naming_rod_and_vertex() {
    let (sys, mut x) = sys2();
    x[sys.position_index(1, 3) + 2] = f64::NAN;
    for m in all_evaluations_fail(&sys, &x) {
        assert!(
            m.contains("rod 1") && m.contains("vertex 3") && m.contains("not finite"),
            "{m}"
        );
    }
    let (sys, mut x) = sys2();
    x[sys.theta_index(0, 2)] = f64::NEG_INFINITY;
    let m = sys.energy(&x).unwrap_err().to_string();
    assert!(m.contains("rod 0") && m.contains("theta of edge 2"), "{m}");
    assert!(sys.max_source_angle(&x).is_nan() || sys.max_source_angle(&x).is_finite());
    x[sys.position_index(0, 1)] = f64::NAN;
    assert!(sys.max_source_angle(&x).is_nan());
}

#[test]
fn zero_length_edge_at_evaluation() {
    let (sys, mut x) = sys2();
    let (a, b) = (sys.position_index(1, 2), sys.position_index(1, 3));
    for k in 0..3 {
        x[b + k] = x[a + k];
    }
    for m in all_evaluations_fail(&sys, &x) {
        assert!(
            m.contains("rod 1") && m.contains("edge 2 has zero length"),
            "{m}"
        );
    }
}

#[test]
fn reversed_tangent_asks_for_reanchoring() {
    let (mut sys, mut x) = sys2();
    // Turn the whole of rod 1 around (no fold between edges): every tangent reversed.
    for v in 0..=5 {
        let i = sys.position_index(1, v);
        x[i] = -x[i];
        x[i + 1] += 1e-5 * v as f64; // not exactly antiparallel to keep it generic
    }
    for m in all_evaluations_fail(&sys, &x) {
        assert!(
            m.contains("rod 1") && m.contains("re-anchor") && m.contains("continuation"),
            "{m}"
        );
    }
    assert!(sys.max_source_angle(&x) > 179f64.to_radians());
    // Re-anchoring cannot pass through the singularity either…
    assert!(sys.reanchor(&x).is_err());
    // …but a continuation can: turn in steps, re-anchoring between them.
    let x0 = sys.initial_x();
    for s in 1..=6 {
        let a = std::f64::consts::PI * s as f64 / 6.0;
        let mut y = x0.clone();
        for v in 0..=5 {
            let i = sys.position_index(1, v);
            let (px, py) = (x0[i], x0[i + 1]);
            y[i] = px * a.cos() - py * a.sin();
            y[i + 1] = px * a.sin() + py * a.cos();
        }
        assert!(sys.max_source_angle(&y) < 0.6);
        sys.energy(&y).unwrap();
        sys.reanchor(&y).unwrap();
    }
}

#[test]
fn folded_back_edges_are_an_error() {
    // Edge 2 doubles back onto edge 1: infinite curvature at vertex 2.
    let (mut sys, _) = sys2();
    let mut s = straight(4);
    s.positions = vec![
        [0.0; 3],
        [1.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [1.0, 1e-9, 0.0],
        [0.0, 1e-9, 0.0],
    ];
    s.rest_lengths = vec![1.0; 4];
    sys.add_rod(s).unwrap();
    let x = sys.initial_x();
    let m = sys.energy(&x).unwrap_err().to_string();
    assert!(
        m.contains("rod 2") && m.contains("vertex 2") && m.contains("fold back"),
        "{m}"
    );
}

#[test]
fn wrong_lengths_and_indices() {
    let (sys, x) = sys2();
    let m = sys.energy(&x[1..]).unwrap_err().to_string();
    assert!(
        m.contains("x has length") && m.contains(&format!("expected {}", sys.n_vars())),
        "{m}"
    );
    let mut g = vec![0.0; 3];
    let m = sys.energy_gradient(&x, &mut g).unwrap_err().to_string();
    assert!(m.contains("gradient buffer"), "{m}");
    assert!(sys
        .rod_energy(&x, 2)
        .unwrap_err()
        .to_string()
        .contains("rod index 2"));
    assert!(sys.frames(&x, 5).is_err());
    assert!(sys.max_source_angle(&x[1..]).is_nan());
}

#[test]
fn layout_is_per_rod_positions_then_angles() {
    let (sys, x) = sys2();
    assert_eq!(sys.n_vars(), (4 * 4 + 3) + (4 * 5 + 3));
    assert_eq!(sys.rod_offset(1), 19);
    assert_eq!(sys.position_index(1, 2), 19 + 6);
    assert_eq!(sys.theta_index(0, 3), 15 + 3);
    assert_eq!(sys.theta_index(1, 0), 19 + 18);
    assert_eq!(x[sys.position_index(1, 3)], 1.5);
    assert_eq!(sys.n_edges(1), 5);
}

#[test]
fn stiffness_from_section_by_hand() {
    let (e, nu, w, t) = (8e9, 0.3, 0.24, 0.015);
    let s = Stiffness::from_section(e, nu, w, t, TorsionModel::ThinStrip, false).unwrap();
    assert!(rel(s.b22, 540.0) < 1e-12, "{}", s.b22); // 8e9·0.24·0.015³/12
    assert!(rel(s.b11, 138_240.0) < 1e-12, "{}", s.b11); // 8e9·0.015·0.24³/12
    let g = 8e9 / 2.6;
    assert!(rel(s.beta, g * 0.24 * 0.015f64.powi(3) / 3.0) < 1e-12);
    assert!(rel(s.beta, 830.769_230_769_230_8) < 1e-12, "{}", s.beta);
    assert_eq!(s.stretch, 0.0);
    let sv = Stiffness::from_section(e, nu, w, t, TorsionModel::SaintVenant, true).unwrap();
    assert!(rel(sv.beta, s.beta * (1.0 - 0.630 * 0.0625)) < 1e-12);
    assert!(rel(sv.stretch, 2.88e7) < 1e-12);
    assert_eq!((sv.b11, sv.b22), (s.b11, s.b22));
    assert_eq!(TorsionModel::default(), TorsionModel::ThinStrip);
}

#[test]
fn stiffness_errors_name_the_quantity() {
    let tm = TorsionModel::ThinStrip;
    type Section = (f64, f64, f64, f64);
    let cases: [(Section, &str); 10] = [
        ((0.0, 0.3, 0.2, 0.01), "Young's modulus"),
        ((-1.0, 0.3, 0.2, 0.01), "Young's modulus"),
        ((f64::NAN, 0.3, 0.2, 0.01), "Young's modulus"),
        ((8e9, 0.5, 0.2, 0.01), "Poisson"),
        ((8e9, -1.0, 0.2, 0.01), "Poisson"),
        ((8e9, f64::INFINITY, 0.2, 0.01), "Poisson"),
        ((8e9, 0.3, 0.0, 0.01), "width"),
        ((8e9, 0.3, f64::NAN, 0.01), "width"),
        ((8e9, 0.3, 0.2, -0.01), "thickness"),
        ((8e9, 0.3, 0.2, 0.0), "thickness"),
    ];
    for ((e, nu, w, t), q) in cases {
        let m = Stiffness::from_section(e, nu, w, t, tm, false)
            .unwrap_err()
            .to_string();
        assert!(m.contains(q) && m.contains("invalid"), "{m}");
    }
    let m = Stiffness::from_section(8e9, 0.3, 0.01, 0.02, TorsionModel::SaintVenant, false)
        .unwrap_err()
        .to_string();
    assert!(m.contains("thickness") && m.contains("Saint-Venant"), "{m}");
}
