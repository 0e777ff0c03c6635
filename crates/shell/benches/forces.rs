//! Energy + forces (all elastic terms, exact gradients) at ~10k and ~50k
//! triangles, and one full Newmark step without contact. Prints medians at
//! the end.

#[path = "scene.rs"]
mod scene;

use criterion::{black_box, BenchmarkId, Criterion, Throughput};
use shell::vec3::{to_raw, P3};
use shell::{ContactOptions, ShellEnergy, Simulation, SimulationOptions, Topology};

const SIZES: [(&str, usize, f64); 2] = [("10k", 3, 0.046), ("50k", 9, 0.029)];

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let mut lines = Vec::new();
    let mut group = c.benchmark_group("shell_forces");
    for (name, panels, h) in SIZES {
        let (mesh, mat) = scene::scene(panels, h);
        let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
        let tri_mat = vec![mat; mesh.triangle_count()];
        let energy = ShellEnergy::new(
            mesh.rest_positions(),
            mesh.triangles(),
            &topo,
            &tri_mat,
            &Default::default(),
        )
        .unwrap();
        let mut x: Vec<P3> = Vec::new();
        to_raw(mesh.positions(), &mut x);
        let mut g = vec![[0.0; 3]; x.len()];
        let tris = mesh.triangle_count();
        group.throughput(Throughput::Elements(tris as u64));
        group.bench_with_input(BenchmarkId::new("energy_gradient", name), &x, |b, x| {
            b.iter(|| {
                g.iter_mut().for_each(|v| *v = [0.0; 3]);
                black_box(energy.add_gradient_raw(black_box(x), &mut g))
            })
        });
        let t = scene::median_secs(51, || {
            g.iter_mut().for_each(|v| *v = [0.0; 3]);
            black_box(energy.add_gradient_raw(&x, &mut g));
        });
        lines.push(format!(
            "energy+forces {name}: {tris} triangles, {} hinges: median {:.3} ms ({:.1} ns/triangle)",
            topo.hinges.len(),
            t * 1e3,
            t * 1e9 / tris as f64
        ));
        let opts = SimulationOptions {
            contact: ContactOptions {
                enabled: false,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut sim = Simulation::with_material(mesh.clone(), mat, opts).unwrap();
        sim.fix_supports().unwrap();
        group.bench_function(BenchmarkId::new("newmark_step_no_contact", name), |b| {
            b.iter(|| black_box(sim.step().unwrap()))
        });
        let t = scene::median_secs(51, || {
            black_box(sim.step().unwrap());
        });
        lines.push(format!(
            "newmark step without contact {name}: median {:.3} ms",
            t * 1e3
        ));
    }
    group.finish();
    c.final_summary();
    for l in lines {
        println!("{l}");
    }
}
