//! `Simulation::potential` is the potential of `Simulation::forces`:
//! central differences of the potential against the net force at a
//! random configuration with couplings, gravity and active repulsion.

mod common;

use common::*;
use shell::{
    ContactOptions, Coupling, Material, RodStrip, ShellMesh, Simulation, SimulationOptions,
    StripOptions, V3,
};

/// Two parallel strips 12 mm apart (within the repulsion range of 20 mm
/// panels), A clamped at its ends, coupled by a vector and a distance
/// spring, under gravity, at a randomly perturbed configuration.
fn simulation(seed: u64) -> Simulation {
    let mut mesh = ShellMesh::new();
    let (xa, ma) = straight_rod(10, 1.0, V3::zeros());
    let (xb, mb) = straight_rod(10, 0.8, V3::new(0.1, 0.013, 0.012));
    for (x, m, w) in [(&xa, &ma, 0.2), (&xb, &mb, 0.15)] {
        mesh.add_strip(
            RodStrip {
                centreline: x,
                m1: m,
                width: w,
            },
            &StripOptions::default(),
        )
        .unwrap();
    }
    let nb = mesh.panels()[1].vertex_offset;
    // Soft couplings and repulsion: their forces are of the order of the
    // weights, so that the check of the non-elastic part sees all three.
    let opts = SimulationOptions {
        gravity: Some(V3::new(0.0, 0.0, -9.81)),
        contact: ContactOptions {
            repulsion_stiffness: Some(10.0),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut sim = Simulation::with_material(
        mesh,
        // Soft, so that the elastic energy does not swamp the other terms in
        // the difference of the non-elastic check.
        Material {
            young: 1e5,
            ..Material::timber(0.02)
        },
        opts,
    )
    .unwrap();
    let supports = sim.mesh().panels()[0].supports.clone();
    sim.fix_vertices(&supports).unwrap();
    let ca = sim.mesh().panels()[0].centreline[5];
    let cb = sim.mesh().panels()[1].centreline[4];
    sim.add_coupling(Coupling {
        stiffness: Some(10.0),
        ..Coupling::vector(ca, cb, V3::new(0.0, 0.0, -0.015))
    })
    .unwrap();
    sim.add_coupling(Coupling {
        stiffness: Some(10.0),
        ..Coupling::distance(ca - 2, nb + 3, 0.05)
    })
    .unwrap();
    let mut r = rng(seed);
    let x: Vec<V3> = sim
        .positions()
        .iter()
        .map(|p| p + random_v3(&mut r, 1e-3))
        .collect();
    sim.set_positions(&x).unwrap();
    assert_eq!(
        sim.refresh_contact().unwrap(),
        0,
        "the strips must not cross"
    );
    sim
}

/// Best relative error over a step sweep of the central difference of `e`
/// against `g` (free vertices only; `g` is ∂e/∂x there).
fn fd_error(sim: &Simulation, g: &[V3], e: &dyn Fn(&[V3]) -> f64) -> f64 {
    let x = sim.positions().to_vec();
    let free: Vec<usize> = (0..x.len()).filter(|&i| !sim.fixed()[i]).collect();
    let gnorm = free
        .iter()
        .map(|&i| g[i].norm_squared())
        .sum::<f64>()
        .sqrt();
    assert!(gnorm > 0.0);
    let mut best = f64::INFINITY;
    for k in 3..9 {
        let h = 10f64.powi(-k);
        let mut y = x.clone();
        let mut err2 = 0.0;
        for &i in &free {
            for d in 0..3 {
                let o = y[i][d];
                y[i][d] = o + h;
                let ep = e(&y);
                y[i][d] = o - h;
                let em = e(&y);
                y[i][d] = o;
                err2 += ((ep - em) / (2.0 * h) - g[i][d]).powi(2);
            }
        }
        best = best.min(err2.sqrt() / gnorm);
    }
    best
}

#[test]
fn forces_are_minus_the_gradient_of_the_potential() {
    for seed in [1, 2] {
        let sim = simulation(seed);
        let x = sim.positions().to_vec();
        assert!(sim.repulsion_energy() > 0.0, "no active repulsion pair");
        let f = sim.forces();
        assert_eq!(f, sim.forces_at(&x));
        assert_eq!(sim.potential(), sim.potential_at(&x));
        for (i, fi) in f.iter().enumerate() {
            if sim.fixed()[i] {
                assert_eq!(*fi, V3::zeros());
            }
        }
        let g: Vec<V3> = f.iter().map(|v| -v).collect();
        let err = fd_error(&sim, &g, &|y| sim.potential_at(y));
        assert!(err <= 1e-6, "seed {seed}: total, relative error {err:e}");

        // The non-elastic part alone (couplings, repulsion, gravity), so that
        // the stiff elastic terms cannot hide an error there.
        let mut ge = vec![V3::zeros(); x.len()];
        sim.energy_terms().add_gradient(&x, &mut ge);
        let g2: Vec<V3> = g.iter().zip(&ge).map(|(a, b)| a - b).collect();
        let terms = sim.energy_terms();
        let err2 = fd_error(&sim, &g2, &|y| {
            sim.potential_at(y) - terms.energy(y).total()
        });
        assert!(
            err2 <= 1e-6,
            "seed {seed}: non-elastic, relative error {err2:e}"
        );
    }
}

#[test]
fn refresh_contact_counts_crossings_and_updates_the_candidates() {
    let mut sim = simulation(3);
    let e0 = sim.potential();
    // Move panel B far up: no repulsion pair is active any more once the
    // candidates are refreshed.
    let nb = sim.mesh().panels()[1].vertex_offset;
    let x: Vec<V3> = sim
        .positions()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i >= nb {
                p + V3::new(0.0, 0.0, 1.0)
            } else {
                *p
            }
        })
        .collect();
    sim.set_positions(&x).unwrap();
    assert_eq!(sim.refresh_contact().unwrap(), 0);
    assert_eq!(sim.repulsion_energy(), 0.0);
    assert!(sim.potential().is_finite() && sim.potential() != e0);
    // Push B through A: crossings are counted.
    let x: Vec<V3> = x
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i >= nb {
                p - V3::new(0.0, 0.0, 1.012)
            } else {
                *p
            }
        })
        .collect();
    sim.set_positions(&x).unwrap();
    assert!(sim.refresh_contact().unwrap() > 0);
}
