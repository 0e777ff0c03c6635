//! The chunked energy pass (crates/rod/src/energy/chunk.rs) reports the same
//! first fault as the edge-by-edge checks, wherever in a long rod it lies, and
//! its energy does not depend on where the chunks fall.

mod common;
use common::*;
use rod::{RodSpec, System};

/// `n` straight edges of 0.1 m along x.
fn straight(n: usize) -> RodSpec {
    RodSpec {
        positions: (0..=n).map(|i| [0.1 * i as f64, 0.0, 0.0]).collect(),
        theta: vec![0.0; n],
        directors: vec![[0.0, 1.0, 0.0]; n],
        rest_lengths: vec![0.1; n],
        stiffness: stiff(2.0, 1.0, 0.5, 0.0),
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: None,
    }
}

/// Two straight rods of `n` and `n2` edges.
fn long_pair(n: usize, n2: usize) -> (System, Vec<f64>) {
    let spec = straight;
    let mut sys = System::new();
    sys.add_rod(spec(n)).unwrap();
    sys.add_rod(spec(n2)).unwrap();
    let x = sys.initial_x();
    (sys, x)
}

fn energy_error(sys: &System, x: &[f64]) -> String {
    let mut g = vec![0.0; sys.n_vars()];
    let a = sys.energy(x).unwrap_err().to_string();
    let b = sys.energy_gradient(x, &mut g).unwrap_err().to_string();
    assert_eq!(a, b);
    a
}

#[test]
fn faults_in_later_chunks_name_their_edge_and_vertex() {
    // Edges 0..99 of rod 1: chunks of 32 edges start at edges 1, 33, 65, 97.
    for edge in [0, 1, 32, 33, 64, 70, 97, 99] {
        let (sys, mut x) = long_pair(5, 100);
        let (a, b) = (sys.position_index(1, edge), sys.position_index(1, edge + 1));
        for k in 0..3 {
            x[b + k] = x[a + k];
        }
        // Later vertices keep their edges' lengths.
        for v in edge + 2..=100 {
            x[sys.position_index(1, v)] -= 0.1;
        }
        let m = energy_error(&sys, &x);
        assert!(
            m.contains("rod 1") && m.contains(&format!("edge {edge} has zero length")),
            "edge {edge}: {m}"
        );
    }
    for vertex in [1, 32, 33, 45, 64, 65, 99] {
        // Rod 1 folded back on itself at `vertex` from the start (so no edge
        // is reversed against its source).
        let (mut sys, _) = long_pair(5, 3);
        let mut spec = straight(100);
        for (v, p) in spec.positions.iter_mut().enumerate().skip(vertex + 1) {
            *p = [
                0.1 * (2.0 * vertex as f64 - v as f64),
                1e-9 * (v - vertex) as f64,
                0.0,
            ];
        }
        sys.add_rod(spec).unwrap();
        let x = sys.initial_x();
        let m = energy_error(&sys, &x);
        assert!(
            m.contains("rod 2")
                && m.contains(&format!("vertex {vertex}"))
                && m.contains("fold back"),
            "vertex {vertex}: {m}"
        );
    }
}

#[test]
fn energy_does_not_depend_on_where_the_chunks_fall() {
    // A bent, twisted rod of 70 edges and the same rod numbered backwards
    // (vertex i becomes 70 − i, θ changes sign with the tangents): its vertices
    // fall on other lanes and chunks (the last chunk's few are the first's).
    let mut r = rng(21);
    let body = random_rod(&mut r, 70, 0.1, 0.3, 3.0, stiff(3.0, 0.4, 0.7, 30.0));
    let mut sys = System::new();
    sys.add_rod(body.clone()).unwrap();
    let x = sys.initial_x();
    let e = sys.energy(&x).unwrap();
    let n = body.theta.len();
    let mut rev = body.clone();
    rev.positions.reverse();
    rev.theta = body.theta.iter().rev().map(|t| -t).collect();
    rev.directors.reverse();
    rev.rest_lengths.reverse();
    let mut sys2 = System::new();
    sys2.add_rod(rev).unwrap();
    let e2 = sys2.energy(&sys2.initial_x()).unwrap();
    assert!(n == 70);
    assert!(
        (e.total - e2.total).abs() <= 1e-12 * e.total,
        "{} vs reversed {}",
        e.total,
        e2.total
    );
}
