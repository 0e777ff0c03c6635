//! Strip meshing and errors as values.

mod common;

use common::*;
use shell::{
    Coupling, EnergyOptions, Material, NewmarkOptions, RodStrip, ShellError, ShellMesh, Simulation,
    SimulationOptions, StripOptions, Topology, V3,
};

fn helix_rod(n: usize) -> (Vec<V3>, Vec<V3>) {
    // A rod along a gentle helix with twisting m1 ⟂ tangent.
    let x: Vec<V3> = (0..=n)
        .map(|i| {
            let s = i as f64 / n as f64;
            V3::new(2.0 * s, 0.3 * (3.0 * s).sin(), 0.2 * (2.0 * s).cos())
        })
        .collect();
    let m1 = (0..n)
        .map(|j| {
            let t = (x[j + 1] - x[j]).normalize();
            let a = 0.8 * j as f64 / n as f64;
            let g = V3::new(0.0, a.cos(), a.sin());
            (g - t * t.dot(&g)).normalize()
        })
        .collect();
    (x, m1)
}

#[test]
fn strip_mesh_is_near_equilateral_with_centreline_and_supports() {
    let (x, m1) = straight_rod(10, 2.0, V3::zeros());
    let mut mesh = ShellMesh::new();
    let p = mesh
        .add_strip(
            RodStrip {
                centreline: &x,
                m1: &m1,
                width: 0.24,
            },
            &StripOptions::default(),
        )
        .unwrap();
    let info = &mesh.panels()[p];
    let lay = info.strip.clone().unwrap();
    assert_eq!(lay.rows % 2, 1);
    assert!(lay.rows >= 3);
    assert!(
        lay.edge_length <= 0.2 * 1.001,
        "never coarser than the rod edge"
    );
    // Every edge within 10 % of h (near-equilateral; the end half-triangles
    // have legs h/2 and √3h/2, which are exempt).
    let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
    let rest = mesh.rest_positions();
    let h = lay.edge_length;
    let mut interior = 0;
    for e in &topo.edges {
        let (a, b) = (rest[e[0]], rest[e[1]]);
        let at_end = [a, b].iter().any(|p| p.x < 1e-9 || p.x > 2.0 - 1e-9);
        if !at_end {
            let l = (b - a).norm();
            assert!((l / h - 1.0).abs() < 0.1, "edge {l} vs h {h}");
            interior += 1;
        }
    }
    assert!(interior > 50);
    // The centreline is the middle row and follows the rod.
    assert_eq!(info.centreline.len(), lay.segments + 1);
    // On a straight rod the current positions are the rest ones: s along x.
    for &v in &info.centreline {
        let p = mesh.positions()[v];
        assert!((p - V3::new(rest[v].x, 0.0, 0.0)).norm() < 1e-12);
    }
    // Supports: every vertex up to the centreline column nearest s = L/n
    // (from either end), and only those.
    let col = |target: f64| {
        info.centreline
            .iter()
            .map(|&v| rest[v].x)
            .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()))
            .unwrap()
    };
    let (lo, hi) = (col(0.2), col(1.8));
    assert!((lo - 0.2).abs() <= h / 2.0 && (hi - 1.8).abs() <= h / 2.0);
    for (i, r) in rest.iter().enumerate() {
        let s = r.x;
        let want = s <= lo + 1e-9 || s >= hi - 1e-9;
        assert_eq!(info.supports.contains(&i), want, "vertex {i} at s {s}");
    }
    // Rod vertex → nearest centreline mesh vertex.
    for i in 0..=10 {
        let v = mesh.centreline_vertex(p, i).unwrap();
        assert!((mesh.positions()[v].x - 0.2 * i as f64).abs() <= h / 2.0 + 1e-12);
    }
    assert!(mesh.centreline_vertex(p, 11).is_err());
    // Orientation: rest normals +z, i.e. along m2 = t × m1.
    for t in mesh.triangles() {
        let n = (rest[t[1]] - rest[t[0]]).cross(&(rest[t[2]] - rest[t[0]]));
        assert!(n.z > 0.0);
    }
}

#[test]
fn strip_follows_a_curved_twisted_rod_and_panels_concatenate() {
    let (x, m1) = helix_rod(30);
    let mut mesh = ShellMesh::new();
    for k in 0..3 {
        let shifted: Vec<V3> = x.iter().map(|p| p + V3::new(0.0, 0.0, k as f64)).collect();
        let id = mesh
            .add_strip(
                RodStrip {
                    centreline: &shifted,
                    m1: &m1,
                    width: 0.2,
                },
                &StripOptions {
                    edge_length: Some(0.05),
                    ..Default::default()
                },
            )
            .unwrap();
        assert_eq!(id, k);
    }
    let panels = mesh.panels();
    assert_eq!(panels.len(), 3);
    assert_eq!(panels[1].vertex_offset, panels[0].vertex_count);
    assert_eq!(panels[2].triangle_offset, 2 * panels[0].triangle_count);
    for (t, &p) in mesh.triangles().iter().zip(mesh.triangle_panels()) {
        let r = panels[p].vertex_offset..panels[p].vertex_offset + panels[p].vertex_count;
        assert!(t.iter().all(|v| r.contains(v)));
    }
    let vp = mesh.vertex_panels();
    assert_eq!(vp[panels[2].vertex_offset], 2);
    // Mesh normals agree with the rod's m2 = t × m1 near each centreline vertex.
    let pos = mesh.positions();
    for (t, &p) in mesh
        .triangles()
        .iter()
        .zip(mesh.triangle_panels())
        .take(panels[0].triangle_count)
    {
        assert_eq!(p, 0);
        let n = (pos[t[1]] - pos[t[0]])
            .cross(&(pos[t[2]] - pos[t[0]]))
            .normalize();
        let c = (pos[t[0]] + pos[t[1]] + pos[t[2]]) / 3.0;
        let j = x
            .windows(2)
            .enumerate()
            .min_by(|a, b| {
                let da = ((a.1[0] + a.1[1]) / 2.0 - c).norm();
                let db = ((b.1[0] + b.1[1]) / 2.0 - c).norm();
                da.total_cmp(&db)
            })
            .unwrap()
            .0;
        let tj = (x[j + 1] - x[j]).normalize();
        assert!(n.dot(&tj.cross(&m1[j])) > 0.9);
    }
    // Nearest vertex queries.
    let v = mesh
        .nearest_vertex(&(x[5] + V3::new(0.0, 0.0, 1.0)), None)
        .unwrap();
    assert_eq!(vp[v], 1);
    let v0 = mesh
        .nearest_vertex(&(x[5] + V3::new(0.0, 0.0, 1.0)), Some(0))
        .unwrap();
    assert_eq!(vp[v0], 0);
    assert!(mesh.nearest_vertex(&V3::zeros(), Some(9)).is_none());
}

#[test]
fn bad_strip_inputs_are_errors() {
    let (x, m1) = straight_rod(4, 1.0, V3::zeros());
    let opts = StripOptions::default();
    let mut mesh = ShellMesh::new();
    fn strip<'a>(c: &'a [V3], m: &'a [V3], w: f64) -> RodStrip<'a> {
        RodStrip {
            centreline: c,
            m1: m,
            width: w,
        }
    }
    let cases: Vec<(Vec<V3>, Vec<V3>, f64, StripOptions)> = vec![
        (vec![], vec![], 0.1, opts.clone()),
        (x.clone(), m1[..3].to_vec(), 0.1, opts.clone()),
        (x.clone(), m1.clone(), 0.0, opts.clone()),
        (x.clone(), m1.clone(), f64::NAN, opts.clone()),
        (x.clone(), vec![V3::zeros(); 4], 0.1, opts.clone()),
        (
            {
                let mut y = x.clone();
                y[2].x = f64::INFINITY;
                y
            },
            m1.clone(),
            0.1,
            opts.clone(),
        ),
        (
            x.clone(),
            m1.clone(),
            0.1,
            StripOptions {
                edge_length: Some(-1.0),
                ..opts.clone()
            },
        ),
        (
            x.clone(),
            m1.clone(),
            0.1,
            StripOptions {
                edge_length: Some(1e-12),
                ..opts.clone()
            },
        ),
        (
            x.clone(),
            m1.clone(),
            0.1,
            StripOptions {
                rest_length: Some(0.0),
                ..opts.clone()
            },
        ),
        (
            x.clone(),
            m1.clone(),
            0.1,
            StripOptions {
                anchors: vec![2, 5],
                ..opts.clone()
            },
        ),
    ];
    for (c, m, w, o) in cases {
        let r = mesh.add_strip(strip(&c, &m, w), &o);
        assert!(r.is_err(), "accepted bad input");
        assert!(!r.unwrap_err().to_string().is_empty());
    }
    assert_eq!(mesh.panels().len(), 0);
}

#[test]
fn bad_meshes_and_options_are_errors_not_panics() {
    let p = vec![
        V3::zeros(),
        V3::new(1.0, 0.0, 0.0),
        V3::new(0.0, 1.0, 0.0),
        V3::new(1.0, 1.0, 0.0),
        V3::new(2.0, 2.0, 0.0),
    ];
    let mat = Material::timber(0.01);
    let sim = |tris: &[[usize; 3]], pos: &[V3]| -> Result<Simulation, ShellError> {
        let mut mesh = ShellMesh::new();
        mesh.add_mesh(pos, None, tris)?;
        Simulation::with_material(mesh, mat, SimulationOptions::default())
    };
    assert!(matches!(sim(&[], &p), Err(ShellError::EmptyMesh)));
    assert!(matches!(
        sim(&[[0, 1, 7]], &p),
        Err(ShellError::IndexOutOfRange { .. })
    ));
    assert!(matches!(
        sim(&[[0, 1, 1]], &p),
        Err(ShellError::DegenerateTriangle { .. })
    ));
    // Collinear rest triangle.
    let line = vec![V3::zeros(), V3::new(1.0, 0.0, 0.0), V3::new(2.0, 0.0, 0.0)];
    assert!(matches!(
        sim(&[[0, 1, 2]], &line),
        Err(ShellError::DegenerateTriangle { .. })
    ));
    // Inconsistent orientation and non-manifold edges.
    assert!(matches!(
        sim(&[[0, 1, 2], [0, 1, 3]], &p),
        Err(ShellError::NonManifold { .. })
    ));
    assert!(matches!(
        sim(&[[0, 1, 2], [1, 0, 3], [0, 1, 4]], &p),
        Err(ShellError::NonManifold { .. })
    ));
    let mut nan = p.clone();
    nan[0].x = f64::NAN;
    assert!(matches!(
        sim(&[[0, 1, 2]], &nan),
        Err(ShellError::NonFinite { .. })
    ));
    // Materials and options.
    let mut mesh = ShellMesh::new();
    mesh.add_mesh(&p, None, &[[0, 1, 2], [1, 3, 2]]).unwrap();
    for m in [
        Material { young: -1.0, ..mat },
        Material {
            poisson: 0.5,
            ..mat
        },
        Material {
            thickness: 0.0,
            ..mat
        },
        Material {
            density: f64::NAN,
            ..mat
        },
    ] {
        assert!(Simulation::with_material(mesh.clone(), m, SimulationOptions::default()).is_err());
    }
    assert!(Simulation::new(mesh.clone(), &[], SimulationOptions::default()).is_err());
    for o in [
        SimulationOptions {
            newmark: NewmarkOptions {
                stability: 2.5,
                ..Default::default()
            },
            ..Default::default()
        },
        SimulationOptions {
            newmark: NewmarkOptions {
                dt: 0.0,
                ..Default::default()
            },
            ..Default::default()
        },
        SimulationOptions {
            gravity: Some(V3::new(0.0, f64::NAN, 0.0)),
            ..Default::default()
        },
        SimulationOptions {
            energy: EnergyOptions {
                length_coefficient: -1.0,
                ..Default::default()
            },
            ..Default::default()
        },
        SimulationOptions {
            residual_tolerance: Some(f64::INFINITY),
            ..Default::default()
        },
    ] {
        assert!(Simulation::with_material(mesh.clone(), mat, o).is_err());
    }
    let mut s = Simulation::with_material(mesh, mat, SimulationOptions::default()).unwrap();
    assert!(s.fix_vertices(&[10]).is_err());
    assert!(s.add_coupling(Coupling::vector(0, 0, V3::zeros())).is_err());
    assert!(s.add_coupling(Coupling::vector(0, 9, V3::zeros())).is_err());
    assert!(s.add_coupling(Coupling::distance(0, 1, -1.0)).is_err());
    assert!(s
        .add_coupling(Coupling::vector(0, 1, V3::new(f64::NAN, 0.0, 0.0)))
        .is_err());
    assert!(s.set_positions(&[V3::zeros()]).is_err());
    assert!(s.centreline(3).is_err());
    // Vertex 4 belongs to no triangle: it never moves and causes no NaN.
    for _ in 0..10 {
        s.step().unwrap();
    }
    assert!(s
        .positions()
        .iter()
        .all(|v| v.iter().all(|c| c.is_finite())));
}

#[test]
fn a_collapsed_triangle_during_the_run_is_no_panic() {
    // Deform a mesh so a triangle collapses to a point: energies skip the
    // undefined hinge gradients, and everything stays finite or errors.
    let mesh = small_strip(4, 1.0, 0.2, 3);
    let mut x = mesh.positions().to_vec();
    let t = mesh.triangles()[5];
    x[t[1]] = x[t[0]];
    x[t[2]] = x[t[0]];
    let mut sim =
        Simulation::with_material(mesh, Material::timber(0.01), SimulationOptions::default())
            .unwrap();
    sim.set_positions(&x).unwrap();
    for _ in 0..50 {
        match sim.step() {
            Ok(r) => assert!(r.residual.is_finite() || r.residual == f64::INFINITY),
            Err(e) => {
                assert!(matches!(e, ShellError::NonFinite { .. }));
                break;
            }
        }
    }
    let _ = sim.intersections();
}
