//! Bench scene: timber panels (0.24 m × 15 mm, 8 m) as arched, twisted
//! strips crossing in plan like a gridshell, so the contact phase has real
//! work (overlaps at the crossings, no flat coplanar neighbours).

use shell::{Material, RodStrip, ShellMesh, StripOptions, V3};

/// `panels` strips with mesh edge `h`.
pub fn scene(panels: usize, h: f64) -> (ShellMesh, Material) {
    let n = 80;
    let mut mesh = ShellMesh::new();
    for k in 0..panels {
        let along_x = k % 2 == 0;
        let offset = (k / 2) as f64 * 0.9 - 0.45 * (panels / 2) as f64;
        let x: Vec<V3> = (0..=n)
            .map(|i| {
                let s = i as f64 / n as f64;
                let a = -3.2 + 6.4 * s;
                let z = 2.0 * (std::f64::consts::PI * s).sin() + if along_x { 0.0 } else { 0.05 };
                if along_x {
                    V3::new(a, offset, z)
                } else {
                    V3::new(offset, a, z)
                }
            })
            .collect();
        let m1: Vec<V3> = (0..n)
            .map(|j| {
                let t = (x[j + 1] - x[j]).normalize();
                let phi = 0.6 * (2.0 * std::f64::consts::PI * (j as f64 + 0.5) / n as f64).sin();
                let side = if along_x { V3::y() } else { -V3::x() };
                let g = side * phi.cos() + V3::z() * phi.sin();
                (g - t * t.dot(&g)).normalize()
            })
            .collect();
        mesh.add_strip(
            RodStrip {
                centreline: &x,
                m1: &m1,
                width: 0.24,
            },
            &StripOptions {
                edge_length: Some(h),
                ..Default::default()
            },
        )
        .expect("bench strip");
    }
    (mesh, Material::timber(0.015))
}

/// Median of `reps` timings of `f`, in seconds.
pub fn median_secs(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = std::time::Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[t.len() / 2]
}
