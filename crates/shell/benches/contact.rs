//! Broad (BVH refit + self traversal) and narrow (exact edge–triangle)
//! phase at ~10k and ~50k triangles, one full step with contact, and the
//! exhaustive check. Prints medians and the narrow phase's pairs/s.

#[path = "scene.rs"]
mod scene;

use criterion::{black_box, BenchmarkId, Criterion, Throughput};
use shell::contact::ContactModel;
use shell::{Simulation, SimulationOptions, Topology};

const SIZES: [(&str, usize, f64); 2] = [("10k", 3, 0.046), ("50k", 9, 0.029)];

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let mut lines = Vec::new();
    let mut group = c.benchmark_group("shell_contact");
    for (name, panels, h) in SIZES {
        let (mesh, mat) = scene::scene(panels, h);
        let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
        let mut cm = ContactModel::new(
            mesh.positions(),
            mesh.triangles(),
            mesh.triangle_panels(),
            &topo,
            true,
        );
        let x = mesh.positions().to_vec();
        let tris = mesh.triangle_count();
        let mut crossings = Vec::new();
        let candidates = cm.broad_phase(&x);
        let pairs = cm.narrow_phase(&x, &mut crossings);
        group.throughput(Throughput::Elements(tris as u64));
        group.bench_function(BenchmarkId::new("broad_phase", name), |b| {
            b.iter(|| black_box(cm.broad_phase(black_box(&x))))
        });
        let tb = scene::median_secs(51, || {
            black_box(cm.broad_phase(&x));
        });
        group.bench_function(BenchmarkId::new("narrow_phase", name), |b| {
            b.iter(|| {
                crossings.clear();
                black_box(cm.narrow_phase(black_box(&x), &mut crossings))
            })
        });
        let tn = scene::median_secs(51, || {
            crossings.clear();
            black_box(cm.narrow_phase(&x, &mut crossings));
        });
        lines.push(format!(
            "contact {name}: {tris} triangles, {candidates} candidate pairs, {pairs} crossing pairs, {} crossings",
            crossings.len()
        ));
        lines.push(format!(
            "  broad (refit + traversal) median {:.3} ms; narrow median {:.3} ms = {:.1} M pairs/s; broad+narrow {:.3} ms",
            tb * 1e3,
            tn * 1e3,
            candidates as f64 / tn / 1e6,
            (tb + tn) * 1e3
        ));
        let te = scene::median_secs(3, || {
            black_box(cm.exhaustive_pairs(&x));
        });
        lines.push(format!(
            "  exhaustive exact check median {:.1} ms",
            te * 1e3
        ));
        let mut sim =
            Simulation::with_material(mesh.clone(), mat, SimulationOptions::default()).unwrap();
        sim.fix_supports().unwrap();
        group.bench_function(BenchmarkId::new("full_step", name), |b| {
            b.iter(|| black_box(sim.step().unwrap()))
        });
        let ts = scene::median_secs(51, || {
            black_box(sim.step().unwrap());
        });
        lines.push(format!(
            "  full Newmark step (forces, refit, broad, narrow, push) median {:.3} ms",
            ts * 1e3
        ));
    }
    group.finish();
    c.final_summary();
    for l in lines {
        println!("{l}");
    }
}
