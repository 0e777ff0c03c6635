//! Calibration of the stiffness map against plate and beam theory.

mod common;

use common::*;
use shell::{
    ContactOptions, Material, ShellEnergy, ShellMesh, Simulation, SimulationOptions, Topology, V3,
};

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

/// Energies of a strip meshed from a rod (centreline `x`, width directions
/// `m1`) at the rod's own shape, with anchored rod vertices.
fn rod_shape_energy(
    x: &[V3],
    m1: &[V3],
    w: f64,
    rows: usize,
    anchors: &[usize],
    mat: Material,
) -> (ShellMesh, shell::EnergyBreakdown) {
    let mesh = rod_strip_anchored(x, m1, w, rows, anchors);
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
    (mesh, e)
}

/// Largest relative length change of a mesh edge from rest to current.
fn max_edge_strain(mesh: &ShellMesh) -> f64 {
    let (x, r) = (mesh.positions(), mesh.rest_positions());
    mesh.triangles()
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| ((x[a] - x[b]).norm() / (r[a] - r[b]).norm() - 1.0).abs())
        .fold(0.0, f64::max)
}

/// A strip meshed from a rod bent into a circular arc of radius R (the rod's
/// vertices on the arc, any resolution): the mesh's centreline rounds each
/// rod vertex by the arc tangent to both of its edges at their midpoints
/// (radius R cos(φ/2) for the turning φ per edge, curvature the rod's own
/// 2 tan(φ/2)/l), so an anchored rod vertex is the centreline vertex in the
/// middle of that arc, R(1 − cos(φ/2)) inside the rod's vertex; the membrane
/// is unstrained (the arc is developable) and the bending energy is plate
/// theory D·w/2·κ²·length on those arcs, i.e. 1/(1−ν²) times the rod's
/// discrete Σ EI(2 tan(φ/2))²/(2l) (the clamped half end edges stay
/// straight, as the rod's end edges are: the rod, and the mesh, store
/// (n−1)/n of the continuous arc's EI/(2R²)·L).
/// Meshing on the rod's polyline gave 3.2× at 10 rod edges and 1.18× at 30;
/// the Catmull–Rom mesher sampled at equal curve parameter with the
/// polyline's length at rest put membrane strain into this arc, and its
/// h/h_eq up to 1.14 moved bending by up to 18 %.
#[test]
fn arc_meshed_from_a_coarse_rod_carries_the_plate_bending_energy() {
    let mat = Material::timber(0.015);
    let (w, l, r) = (0.24, 3.0, 2.0);
    for n in [10, 17, 30, 90] {
        let phi = l / n as f64 / r;
        let le = 2.0 * r * (phi / 2.0).sin();
        let kappa = 2.0 * (phi / 2.0).tan() / le;
        let plate = mat.flexural_rigidity() / 2.0 * kappa * kappa * w * le * (n - 1) as f64;
        let x: Vec<V3> = (0..=n)
            .map(|i| {
                let a = l * i as f64 / n as f64 / r;
                V3::new(r * a.sin(), 0.0, r * (1.0 - a.cos()))
            })
            .collect();
        let anchors = [n / 3, 2 * n / 3];
        let (mesh, e) = rod_shape_energy(&x, &vec![V3::y(); n], w, 5, &anchors, mat);
        let info = &mesh.panels()[0];
        let lay = info.strip.clone().unwrap();
        let pos = mesh.positions();
        // How far the rounding arcs pass inside the rod's vertices.
        let cut = r * (1.0 - (l / n as f64 / r / 2.0).cos());
        for &i in &anchors {
            let v = mesh.centreline_vertex(0, i).unwrap();
            let d = (pos[v] - x[i]).norm();
            assert!(
                (d - cut).abs() < 1e-9,
                "anchor {i} of {n}: {d:e} vs {cut:e}"
            );
        }
        // Other rod vertices: that far from the centreline polyline, to
        // within the polyline's own sagitta.
        let sag = lay.edge_length.powi(2) / (8.0 * r * 0.9) + 1e-12;
        for (i, xi) in x.iter().enumerate() {
            let d = info
                .centreline
                .windows(2)
                .map(|s| {
                    let (a, b) = (pos[s[0]], pos[s[1]]);
                    let t = ((xi - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
                    (a + (b - a) * t - xi).norm()
                })
                .fold(f64::INFINITY, f64::min);
            let want = if i == 0 || i == n { 0.0 } else { cut };
            assert!(
                (d - want).abs() <= sag,
                "rod vertex {i} of {n}: {d:e} m off the centreline (rounding {want:e})"
            );
        }
        let ratio = e.bending / plate;
        eprintln!(
            "arc from {n} rod edges: bending / plate = {ratio:.4}, membrane / bending {:.2e}, aspect {:.3}..{:.3}",
            e.membrane / e.bending,
            lay.min_aspect,
            lay.max_aspect
        );
        // The hinges' anisotropy: bending moves by ≈ +1.3 % per 1 % of h/h_eq
        // (here up to 3 %: the anchors leave about 15 segments per span).
        let aspect = (lay.max_aspect - 1.0)
            .abs()
            .max((lay.min_aspect - 1.0).abs());
        assert!(
            (ratio - 1.0).abs() < 0.015 + 1.5 * aspect,
            "{n} rod edges: ratio {ratio}"
        );
        assert!(e.membrane < 1e-3 * e.bending, "membrane {:e}", e.membrane);
        assert!(max_edge_strain(&mesh) < 2e-4);
    }
}

/// A planar elastica-like rod (curvature varying along it, equal edges, the
/// shape of the rod stages' Stage I): developable, so its mesh carries no
/// membrane strain, and its bending energy is 1/(1−ν²) times the rod's
/// discrete Σ EI(2 tan(φ/2))²/(2l) (the plate's cylindrical bending: the
/// rulings across the width are straight).
#[test]
fn planar_elastica_is_meshed_without_membrane_strain() {
    let mat = Material::timber(0.015);
    let (w, l) = (0.24, 8.0);
    let ei = mat.young * w * mat.thickness.powi(3) / 12.0;
    // The centreline's arcs have the rod's own discrete curvature, so their
    // ∫κ² is the rod's sum times φ/(2 tan(φ/2)) ≈ 1 − φ²/12 (φ ≤ 0.24, 0.11,
    // 0.06 rad here); what is left is the hinges' sampling of it (the
    // curvature steps from 0 on the clamped half edges to the most at
    // vertex 1: −0.5 to −1 % on 5 rows) and their anisotropy (+1.3 % per 1 %
    // of h/h_eq). The spline through the vertices gave 1.06 / 1.03 / 1.002.
    for n in [20, 45, 80] {
        let le = l / n as f64;
        // Turning angles of a buckled strip: curvature ∝ cos(πs/L), both signs.
        let phi: Vec<f64> = (1..n)
            .map(|i| 0.6 * le * (std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let mut x = vec![V3::zeros()];
        let mut ang = 0.3f64;
        for j in 0..n {
            if j > 0 {
                ang += phi[j - 1];
            }
            let last = x[j];
            x.push(last + V3::new(ang.cos(), 0.0, ang.sin()) * le);
        }
        let rod: f64 = phi
            .iter()
            .map(|p| ei * (2.0 * (p / 2.0).tan()).powi(2) / (2.0 * le))
            .sum();
        let (mesh, e) = rod_shape_energy(&x, &vec![V3::y(); n], w, 5, &[n / 2], mat);
        let nu = mat.poisson;
        let ratio = e.bending / (rod / (1.0 - nu * nu));
        let strain = max_edge_strain(&mesh);
        eprintln!(
            "elastica {n} edges: bending / (rod/(1−ν²)) {ratio:.4}, membrane / bending {:.2e}, max strain {strain:.2e}",
            e.membrane / e.bending
        );
        let lay = mesh.panels()[0].strip.clone().unwrap();
        let aspect = (lay.max_aspect - 1.0)
            .abs()
            .max((lay.min_aspect - 1.0).abs());
        assert!(
            (ratio - 1.0).abs() < 0.012 + 1.5 * aspect,
            "{n}: {ratio} (aspect {aspect})"
        );
        assert!(
            e.membrane < 1e-3 * e.bending,
            "{n}: membrane {:e}",
            e.membrane
        );
        assert!(strain < 2e-4, "{n}: strain {strain}");
    }
}

/// A straight rod twisted at rate τ: the mesh through its vertices and
/// material frame is the helicoid, whose bending + Gaussian term is the
/// plate's D(1−ν)τ²A = the rod's GJτ²/2 per length (thin strip), and whose
/// only membrane strain is the helicoid's own stretch of the rows at u,
/// u²τ²/2 (energy E t τ⁴ w⁵/(640(1−ν²)) per length with the rulings
/// straight), approached from above as rows are added (the rows sample u⁴).
#[test]
fn twisted_rod_is_meshed_as_its_helicoid() {
    let mat = Material::timber(0.015);
    let (w, l, n, tau) = (0.24, 6.0, 40, 0.5);
    let g = mat.young / (2.0 * (1.0 + mat.poisson));
    let rod_twist = 0.5 * g * w * mat.thickness.powi(3) / 3.0 * tau * tau * l;
    let helicoid = mat.young * mat.thickness * tau.powi(4) * w.powi(5)
        / (640.0 * (1.0 - mat.poisson.powi(2)))
        * l;
    let x: Vec<V3> = (0..=n)
        .map(|i| V3::new(l * i as f64 / n as f64, 0.0, 0.0))
        .collect();
    let m1: Vec<V3> = (0..n)
        .map(|j| {
            let a = tau * l * (j as f64 + 0.5) / n as f64;
            V3::new(0.0, a.cos(), a.sin())
        })
        .collect();
    let mut last = f64::INFINITY;
    for rows in [5, 9, 17] {
        let (mesh, e) = rod_shape_energy(&x, &m1, w, rows, &[], mat);
        let twist = (e.bending + e.gauss) / rod_twist;
        let stretch = e.membrane / helicoid;
        eprintln!(
            "twisted rod, {rows} rows (h {:.4}): (bending+gauss)/rod twist {twist:.4}, membrane / helicoid stretch {stretch:.3}",
            mesh.panels()[0].strip.as_ref().unwrap().edge_length
        );
        assert!((twist - 1.0).abs() < 0.04, "{rows} rows: {twist}");
        assert!(stretch > 0.97 && stretch < last, "{rows} rows: {stretch}");
        last = stretch;
    }
    assert!(last < 1.1, "17 rows: {last}");
}

/// Rotates `v` about the unit axis `a` by `angle` (Rodrigues).
fn rotate(v: V3, a: V3, angle: f64) -> V3 {
    let (s, c) = angle.sin_cos();
    v * c + a.cross(&v) * s + a * a.dot(&v) * (1.0 - c)
}

/// A discrete rod bent about its weak axis and twisted at once, at constant
/// discrete strains: each edge's frame is the last one turned by ψ = (τl, κl,
/// 0) in its own axes (half the twist, the bend, the other half), so the rod
/// has no strong-axis curvature. Meshed coarsely (the gridshell at 25 edges: 0.8
/// rad turning and 0.3 rad twist per edge), the ribbon's rows carry only the
/// helicoid's stretch, and bending + Gaussian term is the rod's plate energy
/// times φ/(2 tan(φ/2)) (the arcs that round the vertices have the rod's
/// curvature over lφ/(2 tan(φ/2)) of each edge). The previous mesher (m₁
/// blended between edges on a spline through the vertices) leaned the
/// curvature into the width by up to ±sin(Δθ/2): on such a rod at 25 edges
/// (turned by exp(ψ) at each vertex) its membrane was 2.8× the helicoid's
/// and bending + Gaussian term 0.90 of the rod's plate energy.
#[test]
fn bent_and_twisted_coarse_rod_carries_only_the_helicoid_stretch() {
    let mat = Material::timber(0.015);
    let (w, len) = (0.24, 10.0);
    let nu = mat.poisson;
    let ei = mat.young * w * mat.thickness.powi(3) / 12.0;
    let gj = mat.young / (2.0 * (1.0 + nu)) * w * mat.thickness.powi(3) / 3.0;
    for n in [25, 50, 100] {
        let l = len / n as f64;
        let (tw, bend) = (0.75 * l, 2.0 * l);
        let mut frame = [V3::x(), V3::y(), V3::z()];
        let (mut x, mut m1) = (vec![V3::zeros()], Vec::new());
        for _ in 0..n {
            let last = x[x.len() - 1];
            x.push(last + frame[0] * l);
            m1.push(frame[1]);
            // Half the twist about t, the bend about the half-twisted m₁, the
            // other half about the new t: the turning's axis is the mean of
            // the two edges' m₁, so the rod's strong-axis curvature is zero.
            let [t, a, b] = frame;
            let (a, b) = (rotate(a, t, tw / 2.0), rotate(b, t, tw / 2.0));
            let (t, b) = (rotate(t, a, bend), rotate(b, a, bend));
            frame = [t, rotate(a, t, tw / 2.0), rotate(b, t, tw / 2.0)];
        }
        // The rod's discrete energies: turning φ and twist against parallel
        // transport at every interior vertex.
        let (mut rod_bend, mut rod_twist, mut helicoid) = (0.0, 0.0, 0.0);
        for j in 1..n {
            let (ta, tb) = ((x[j] - x[j - 1]) / l, (x[j + 1] - x[j]) / l);
            let axis = ta.cross(&tb);
            let phi = axis.norm().atan2(ta.dot(&tb));
            let moved = rotate(m1[j - 1], axis.normalize(), phi);
            let twist = moved.cross(&m1[j]).dot(&tb).atan2(moved.dot(&m1[j]));
            rod_bend += ei * (2.0 * (phi / 2.0).tan() / l).powi(2) * l / 2.0;
            rod_twist += gj * (twist / l).powi(2) * l / 2.0;
            helicoid += mat.young * mat.thickness * w.powi(5) / (640.0 * (1.0 - nu * nu))
                * (twist / l).powi(4)
                * l;
        }
        let phi = 2.0 * (bend / 2.0).tan().atan(); // ≈ the turning per vertex
        let smooth = phi / (2.0 * (phi / 2.0).tan());
        let (_, e) = rod_shape_energy(&x, &m1, w, 5, &[], mat);
        let plate = (rod_bend / (1.0 - nu * nu) + rod_twist) * smooth;
        let bending = (e.bending + e.gauss) / plate;
        let stretch = e.membrane / helicoid;
        eprintln!(
            "bent and twisted rod, {n} edges: (bending+gauss) / (plate × φ/(2tan(φ/2))) {bending:.4}, membrane / helicoid stretch {stretch:.3}"
        );
        assert!((bending - 1.0).abs() < 0.02, "{n} edges: {bending}");
        assert!(stretch > 0.7 && stretch < 1.15, "{n} edges: {stretch}");
    }
}

/// The aspect h/h_eq between anchors is within 1/(2m) of 1 for m segments
/// between them, whatever the rod's edge, and the rows are √3/2·h_eq apart.
#[test]
fn aspect_is_held_near_equilateral_between_anchors() {
    for (w, l, n) in [
        (0.24, 14.0, 30),
        (0.24, 14.0, 120),
        (0.65, 14.0, 60),
        (0.2, 6.8, 80),
    ] {
        let (x, m1) = straight_rod(n, l, V3::zeros());
        let anchors = [n / 4, n / 2, 3 * n / 4];
        let (mesh, _) = rod_shape_energy(&x, &m1, w, 5, &anchors, Material::timber(0.015));
        let lay = mesh.panels()[0].strip.clone().unwrap();
        let k = (lay.rows - 1) / 2;
        let h_eq = w / (k as f64 * 3f64.sqrt());
        let m_min = (l / 4.0 / h_eq).round();
        let bound = 0.5 / m_min + 1e-9;
        eprintln!(
            "w {w} n {n}: {} rows, aspect {:.4}..{:.4} (bound ±{bound:.4})",
            lay.rows, lay.min_aspect, lay.max_aspect
        );
        assert!(lay.max_aspect - 1.0 <= bound && 1.0 - lay.min_aspect <= bound);
        for &a in &anchors {
            let v = mesh.centreline_vertex(0, a).unwrap();
            assert!((mesh.positions()[v] - x[a]).norm() < 1e-12);
        }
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
