//! Energy + gradient of 1, 5 and 20 rods × 100 edges at a curved, twisted
//! configuration away from the sources. Prints ns per vertex at the end
//! (median of repeated timings), the figure issue 11's ≤ 50 ns target refers to.
//! `ENERGY_REPS=n` / `HESSIAN_REPS=n`: only n evaluations of the 20-rod case, for
//! `perf stat` (fixed work, steadier than the wall clock on a shared machine).

use criterion::{black_box, BenchmarkId, Criterion, Throughput};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rod::{RodSpec, Stiffness, System, TorsionModel};
use std::time::Instant;

const EDGES: usize = 100;

fn unit(rng: &mut StdRng) -> Vector3<f64> {
    Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    )
    .normalize()
}

/// `rods` curved timber panels, and a point with tangents ~40° from the sources.
fn setup(rods: usize) -> (System, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(rods as u64);
    let stiffness =
        Stiffness::from_section(8e9, 0.3, 0.24, 0.015, TorsionModel::ThinStrip, false).unwrap();
    let mut sys = System::new();
    for r in 0..rods {
        let mut t = Vector3::x();
        let mut p = Vector3::new(0.0, r as f64, 0.0);
        let mut positions = vec![[p.x, p.y, p.z]];
        for _ in 0..EDGES {
            let axis = Unit::new_normalize(t.cross(&unit(&mut rng)));
            t = Rotation3::from_axis_angle(&axis, rng.gen_range(0.0..0.1)) * t;
            p += t * 0.1;
            positions.push([p.x, p.y, p.z]);
        }
        sys.add_rod(RodSpec {
            positions,
            theta: (0..EDGES).map(|j| 0.05 * j as f64).collect(),
            directors: vec![[0.0, 0.0, 1.0]; EDGES],
            rest_lengths: vec![0.1; EDGES],
            stiffness,
            rest_curvature: None,
            rest_twist: None,
            vertex_loads: None,
            reference_twist: None,
        })
        .unwrap();
    }
    let mut x = sys.initial_x();
    for r in 0..rods {
        let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.7);
        for v in 0..=EDGES {
            let i = sys.position_index(r, v);
            let q = rot
                * Vector3::new(x[i], x[i + 1], x[i + 2])
                * (1.0 + 0.3 * v as f64 / EDGES as f64);
            x[i..i + 3].copy_from_slice(&[q.x, q.y, q.z]);
        }
        for j in 0..EDGES {
            x[sys.theta_index(r, j)] += (0.3 * j as f64).sin();
        }
    }
    (sys, x)
}

const SIZES: [usize; 3] = [1, 5, 20];

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("energy_gradient");
    for rods in SIZES {
        let (sys, x) = setup(rods);
        let mut g = vec![0.0; sys.n_vars()];
        group.throughput(Throughput::Elements((rods * (EDGES + 1)) as u64));
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{rods}x{EDGES}")),
            &rods,
            |b, _| {
                b.iter(|| {
                    sys.energy_gradient(black_box(&x), black_box(&mut g))
                        .unwrap()
                })
            },
        );
    }
    group.finish();
}

fn report_ns_per_vertex() {
    for rods in SIZES {
        let (sys, x) = setup(rods);
        let mut g = vec![0.0; sys.n_vars()];
        let reps = 20_000 / rods;
        let mut samples: Vec<f64> = (0..31)
            .map(|_| {
                let t0 = Instant::now();
                for _ in 0..reps {
                    black_box(
                        sys.energy_gradient(black_box(&x), black_box(&mut g))
                            .unwrap(),
                    );
                }
                t0.elapsed().as_secs_f64() / reps as f64
            })
            .collect();
        samples.sort_by(f64::total_cmp);
        let med = samples[samples.len() / 2];
        let verts = rods * (EDGES + 1);
        println!(
            "energy_gradient {rods}x{EDGES}: median {:.2} µs per call, ns_per_vertex={:.1}",
            med * 1e6,
            med * 1e9 / verts as f64
        );
    }
}

/// The exact energy Hessian (σ = 1, no constraints) of the same systems.
fn report_hessian_ns_per_vertex() {
    for rods in SIZES {
        let (sys, x) = setup(rods);
        let mut h = vec![0.0; sys.hessian_nnz()];
        let reps = 2_000 / rods;
        let mut samples: Vec<f64> = (0..31)
            .map(|_| {
                let t0 = Instant::now();
                for _ in 0..reps {
                    sys.hessian_values(black_box(&x), 1.0, &[], black_box(&mut h))
                        .unwrap();
                }
                t0.elapsed().as_secs_f64() / reps as f64
            })
            .collect();
        samples.sort_by(f64::total_cmp);
        let med = samples[samples.len() / 2];
        let verts = rods * (EDGES + 1);
        println!(
            "hessian {rods}x{EDGES}: median {:.2} µs per call, hessian_ns_per_vertex={:.1}",
            med * 1e6,
            med * 1e9 / verts as f64
        );
    }
}

fn main() {
    if std::env::args().any(|a| a == "--energy-only") {
        report_ns_per_vertex();
        return;
    }
    if std::env::args().any(|a| a == "--hessian-only") {
        report_hessian_ns_per_vertex();
        return;
    }
    if let Ok(n) = std::env::var("HESSIAN_REPS") {
        // Fixed work for CPU-time measurements (perf stat) on a shared machine.
        let (sys, x) = setup(20);
        let mut h = vec![0.0; sys.hessian_nnz()];
        for _ in 0..n.parse::<usize>().unwrap() {
            sys.hessian_values(black_box(&x), 1.0, &[], black_box(&mut h))
                .unwrap();
        }
        return;
    }
    if let Ok(n) = std::env::var("ENERGY_REPS") {
        let (sys, x) = setup(20);
        let mut g = vec![0.0; sys.n_vars()];
        for _ in 0..n.parse::<usize>().unwrap() {
            black_box(
                sys.energy_gradient(black_box(&x), black_box(&mut g))
                    .unwrap(),
            );
        }
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    c.final_summary();
    report_ns_per_vertex();
    report_hessian_ns_per_vertex();
}
