//! Broad phase (a rebuild of the cached list, a reuse, and their mix along
//! a relaxation), narrow phase (exact edge–triangle) at ~10k and ~50k
//! triangles, one full step with contact, and the exhaustive check. The
//! contact model is the simulation's: self contact, proximity query on.
//! Prints medians, the narrow phase's pairs/s and the rebuild rate.

#[path = "scene.rs"]
mod scene;

use criterion::{black_box, BenchmarkId, Criterion, Throughput};
use shell::contact::ContactModel;
use shell::simulation::PROXIMITY_RANGE;
use shell::{Simulation, SimulationOptions, Topology, V3};

const SIZES: [(&str, usize, f64); 2] = [("10k", 3, 0.046), ("50k", 9, 0.029)];

/// Steps of the relaxation replayed through the broad phase.
const TRAJECTORY: usize = 200;

/// Benches (as `id`/`name`) and times broad phases alternating between
/// two positions; returns the median (s).
fn alternating(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    id: &str,
    name: &str,
    cm: &mut ContactModel,
    x: [&[V3]; 2],
) -> f64 {
    let mut k = 0;
    let mut call = || {
        k += 1;
        black_box(cm.broad_phase(x[k % 2]).unwrap())
    };
    group.bench_function(BenchmarkId::new(id, name), |b| b.iter(&mut call));
    scene::median_secs(51, || {
        call();
    })
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let mut lines = Vec::new();
    let mut group = c.benchmark_group("shell_contact");
    for (name, panels, h) in SIZES {
        let (mesh, mat) = scene::scene(panels, h);
        let topo = Topology::build(mesh.vertex_count(), mesh.triangles()).unwrap();
        let mut sim =
            Simulation::with_material(mesh.clone(), mat, SimulationOptions::default()).unwrap();
        sim.fix_supports().unwrap();
        let range = sim
            .repulsion()
            .map_or(0.0, |r| PROXIMITY_RANGE * r.max_delta());
        let model = |skin: Option<f64>| {
            let cm = ContactModel::new(
                mesh.positions(),
                mesh.triangles(),
                mesh.triangle_panels(),
                &topo,
                true,
            )
            .with_proximity(mesh.positions(), range);
            match skin {
                Some(s) => cm.with_skin_margin(s),
                None => cm,
            }
        };
        let x = mesh.positions().to_vec();
        let moved = |d: f64| -> Vec<V3> { x.iter().map(|p| p.add_scalar(d)).collect() };
        let tris = mesh.triangle_count();
        group.throughput(Throughput::Elements(tris as u64));

        // Skin 0 and two positions: every call rebuilds.
        let mut cm = model(Some(0.0));
        let t_rebuild = alternating(
            &mut group,
            "broad_rebuild",
            name,
            &mut cm,
            [&x, &moved(1e-9)],
        );
        // The default skin and two positions within it: every call reuses.
        let mut cm = model(None);
        let skin = cm.skin_margin();
        let t_reuse = alternating(
            &mut group,
            "broad_reuse",
            name,
            &mut cm,
            [&x, &moved(0.1 * skin)],
        );

        let mut crossings = Vec::new();
        let candidates = cm.broad_phase(&x).unwrap();
        let pairs = cm.narrow_phase(&x, &mut crossings);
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
            "contact {name}: {tris} triangles, {candidates} candidate pairs, {} proximity pairs, \
             {pairs} crossing pairs, {} crossings",
            cm.proximity_pairs().len(),
            crossings.len()
        ));
        lines.push(format!(
            "  broad: rebuild median {:.3} ms, reuse median {:.3} ms (skin {:.2} mm); \
             narrow median {:.3} ms = {:.1} M pairs/s",
            t_rebuild * 1e3,
            t_reuse * 1e3,
            skin * 1e3,
            tn * 1e3,
            candidates as f64 / tn / 1e6,
        ));

        // The relaxation's own positions, replayed: how often it rebuilds.
        let trajectory: Vec<Vec<V3>> = (0..TRAJECTORY)
            .map(|_| {
                sim.step().unwrap();
                sim.positions().to_vec()
            })
            .collect();
        for (label, skin) in [("default skin", None), ("skin 0", Some(0.0))] {
            let mut cm = model(skin);
            let start = std::time::Instant::now();
            for xs in &trajectory {
                black_box(cm.broad_phase(xs).unwrap());
            }
            let t = start.elapsed().as_secs_f64() / TRAJECTORY as f64;
            lines.push(format!(
                "  along {TRAJECTORY} relaxation steps, {label}: {} rebuilds, mean broad {:.3} ms",
                cm.rebuilds(),
                t * 1e3
            ));
        }

        let te = scene::median_secs(3, || {
            black_box(cm.exhaustive_pairs(&x));
        });
        lines.push(format!(
            "  exhaustive exact check median {:.1} ms",
            te * 1e3
        ));
        group.bench_function(BenchmarkId::new("full_step", name), |b| {
            b.iter(|| black_box(sim.step().unwrap()))
        });
        let ts = scene::median_secs(51, || {
            black_box(sim.step().unwrap());
        });
        lines.push(format!(
            "  full Newmark step (forces, broad, narrow, push) median {:.3} ms",
            ts * 1e3
        ));
    }
    group.finish();
    c.final_summary();
    for l in lines {
        println!("{l}");
    }
}
