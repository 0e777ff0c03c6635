//! Calibration of the stiffness map against plate and beam theory.

mod common;

use common::*;
use shell::{ContactOptions, Material, ShellEnergy, Simulation, SimulationOptions, Topology, V3};

/// A flat n × n equilateral lattice (edge h, turned by `angle`) and its energies.
fn lattice_energy(
    n: usize,
    h: f64,
    angle: f64,
    mat: Material,
) -> (Vec<V3>, Vec<[usize; 3]>, Topology, ShellEnergy) {
    let (rest, tris) = equilateral_lattice(n, n, h, angle);
    let topo = Topology::build(rest.len(), &tris).unwrap();
    let e = ShellEnergy::new(
        &rest,
        &tris,
        &topo,
        &vec![mat; tris.len()],
        &Default::default(),
    )
    .unwrap();
    (rest, tris, topo, e)
}

#[test]
fn cylinder_bending_energy_matches_plate_theory() {
    let mat = Material::timber(0.002);
    let d = mat.flexural_rigidity();
    for (angle, r) in [
        (0.0, 0.5),
        (0.3, 0.5),
        (std::f64::consts::FRAC_PI_2, 0.8),
        (1.0, 2.0),
    ] {
        let (rest, tris, topo, e) = lattice_energy(90, 0.004, angle, mat);
        let x = roll(&rest, r);
        // Area of the triangles (isometric: rest area) and of the interior
        // hinges' stencil: boundary edges carry no hinge, so compare on the
        // area that hinges cover, Σ (A₁+A₂)/3 over hinges.
        let area: f64 = topo
            .hinge_triangles
            .iter()
            .map(|t| {
                t.iter()
                    .map(|&k| {
                        let [a, b, c] = tris[k];
                        0.5 * (rest[b] - rest[a]).cross(&(rest[c] - rest[a])).norm()
                    })
                    .sum::<f64>()
                    / 3.0
            })
            .sum();
        let eb = e.energy(&x).bending;
        let plate = d * area / (2.0 * r * r);
        let rel = (eb - plate).abs() / plate;
        assert!(
            rel < 0.02,
            "angle {angle} R {r}: E_B {eb:e} vs D·A/(2R²) {plate:e} ({rel:.4})"
        );
        // The membrane is unstrained by an isometric roll (up to chords).
        assert!(e.energy(&x).membrane < 1e-3 * eb);
    }
}

#[test]
fn cylinder_energy_scales_like_inverse_radius_squared() {
    let mat = Material::timber(0.002);
    let (rest, _, _, e) = lattice_energy(40, 0.01, 0.2, mat);
    let e1 = e.energy(&roll(&rest, 1.0)).bending;
    let e2 = e.energy(&roll(&rest, 2.0)).bending;
    assert!(((e1 / e2) - 4.0).abs() < 0.02, "ratio {}", e1 / e2);
}

/// Cantilever strip of `rows` vertex rows under its own weight, clamped on
/// every vertex with s ≤ h (regular rows: s = 0, h; staggered rows: s = 0,
/// h/2). The free part starts on the zigzag between the last fixed vertices,
/// whose mean position is s_c = 3h/4: the beam span is L − s_c.
/// Returns (tip deflection of the centreline, beam theory qℓ⁴/(8EI)).
fn cantilever(rows: usize, l: f64) -> (f64, f64) {
    let w = 0.1;
    let t = 0.02;
    let mat = Material::timber(t);
    let t0 = std::time::Instant::now();
    let mesh = small_strip(20, l, w, rows);
    let p = 0;
    let lay = mesh.panels()[p].strip.clone().unwrap();
    assert_eq!(lay.rows, rows);
    let h = lay.edge_length;
    let clamp: Vec<usize> = (0..mesh.vertex_count())
        .filter(|&i| mesh.rest_positions()[i].x <= h + 1e-12)
        .collect();
    let q = mat.density * 9.81 * t * w;
    let ei = mat.young * w * t.powi(3) / 12.0;
    let span = l - 0.75 * h;
    let beam = q * span.powi(4) / (8.0 * ei);
    let opts = SimulationOptions {
        gravity: Some(V3::new(0.0, 0.0, -9.81)),
        contact: ContactOptions {
            enabled: false,
            ..Default::default()
        },
        residual_tolerance: Some(1e-4 * q * h),
        displacement_tolerance: Some(1e-12),
        mass_update_interval: 0,
        ..Default::default()
    };
    let mut sim = Simulation::with_material(mesh, mat, opts).unwrap();
    sim.fix_vertices(&clamp).unwrap();
    let rep = sim
        .run(1_000_000, 0, |_| true)
        .expect("cantilever relaxation");
    assert!(sim.residual() <= 1e-4 * q * h);
    let tip = -sim.centreline(p).unwrap().last().unwrap().z;
    eprintln!(
        "cantilever rows={rows} L={l}: {} steps in {:?}, tip {tip:.5e} m, beam {beam:.5e} m, ratio {:.4}",
        rep.steps,
        t0.elapsed(),
        tip / beam
    );
    (tip, beam)
}

#[test]
fn cantilever_under_own_weight_matches_beam_theory() {
    let (tip, beam) = cantilever(5, 0.6);
    let rel = (tip - beam).abs() / beam;
    assert!(rel < 0.05, "tip {tip:e} vs beam {beam:e} ({rel:.4})");
}

/// A strip meshed from a rod bent into a circular arc of radius R (the rod's
/// vertices on the arc, any resolution): every rod vertex is a centreline
/// vertex, and the bending energy is within 12 % of plate theory D·A/(2R²)
/// (5 rows: the free edges' hinges cost ~7 %). Meshing on the rod's polyline
/// gave 3.2× at 10 rod edges and 1.18× at 30 (its curvature sits in the
/// hinges at the rod vertices); segment counts that are not a whole number
/// per rod edge start the couplings centimetres off.
#[test]
fn arc_meshed_from_a_coarse_rod_carries_the_plate_bending_energy() {
    let mat = Material::timber(0.015);
    let (w, l, r) = (0.24, 3.0, 2.0);
    let plate = mat.flexural_rigidity() / (2.0 * r * r) * w * l;
    for n in [10, 17, 30, 90] {
        let x: Vec<V3> = (0..=n)
            .map(|i| {
                let a = l * i as f64 / n as f64 / r;
                V3::new(r * a.sin(), 0.0, r * (1.0 - a.cos()))
            })
            .collect();
        let mesh = rod_strip(&x, &vec![V3::y(); n], w, 5);
        for (i, xi) in x.iter().enumerate() {
            let v = mesh.centreline_vertex(0, i).unwrap();
            assert!(
                (mesh.positions()[v] - xi).norm() < 1e-12,
                "rod vertex {i} of {n}"
            );
        }
        let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
        let e = ShellEnergy::new(
            mesh.rest_positions(),
            mesh.triangles(),
            &topo,
            &vec![mat; mesh.triangle_count()],
            &Default::default(),
        )
        .unwrap()
        .energy(mesh.positions());
        let ratio = e.bending / plate;
        eprintln!("arc from {n} rod edges: bending / plate = {ratio:.4}");
        // The mesher's h within 14 % of equilateral moves bending by 1.3 %
        // per 1 %.
        assert!((ratio - 1.0).abs() < 0.12, "{n} rod edges: ratio {ratio}");
    }
}

/// Bending energy (hinges + Gaussian-curvature term) of a strip meshed from a
/// straight rod and mapped onto the helicoid of twist rate τ about its axis.
fn helicoid_bending_energy(n: usize, l: f64, w: f64, rows: usize, tau: f64, gauss: bool) -> f64 {
    let mat = Material {
        poisson: 0.35,
        ..Material::timber(0.012)
    };
    let mesh = small_strip(n, l, w, rows);
    let rest = mesh.rest_positions();
    let x: Vec<V3> = rest
        .iter()
        .map(|p| V3::new(p.x, p.y * (tau * p.x).cos(), p.y * (tau * p.x).sin()))
        .collect();
    let topo = Topology::build(rest.len(), mesh.triangles()).unwrap();
    let opts = shell::EnergyOptions {
        gauss_curvature: gauss,
        ..Default::default()
    };
    let e = ShellEnergy::new(
        rest,
        mesh.triangles(),
        &topo,
        &vec![mat; mesh.triangle_count()],
        &opts,
    )
    .unwrap()
    .energy(&x);
    let plate = mat.flexural_rigidity() * (1.0 - mat.poisson) * tau * tau * w * l;
    (e.bending + e.gauss) / plate
}

#[test]
fn twisted_strip_carries_the_plate_torsion_energy() {
    // Kirchhoff plate: a helicoid (H = 0, K = −τ²) stores D(1−ν)τ² per unit
    // area, i.e. GJτ²/2 per length with J = w t³/3. The hinges alone store
    // about (4/3)Dτ², twice that for timber; the Gaussian-curvature term
    // must bring it back. Strips of 2k+1 rows whose rod edges hold a whole
    // number of equilateral triangles (the mesher's aim; it accepts h up to
    // 14 % off, and twist moves by −2.3 % per 1 % of h/h_eq).
    for (w, rows, per_edge, n) in [
        (0.24, 5, 1, 20),
        (0.24, 7, 2, 24),
        (0.65, 7, 2, 30),
        (0.4, 13, 3, 16),
    ] {
        let k = (rows - 1) / 2;
        let h_eq = w / (k as f64 * 3f64.sqrt());
        let l = n as f64 * per_edge as f64 * h_eq;
        let with = helicoid_bending_energy(n, l, w, rows, 0.4, true);
        let without = helicoid_bending_energy(n, l, w, rows, 0.4, false);
        eprintln!("w {w}, {rows} rows: {with:.4} of plate ({without:.3} without)");
        assert!(
            (with - 1.0).abs() < 0.04,
            "w {w}, {rows} rows: ratio {with}"
        );
        assert!(without > 1.6, "hinges alone: {without}");
    }
}
