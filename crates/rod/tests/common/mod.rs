//! Shared helpers of the integration tests: seeded random rods, strong
//! perturbations away from the source frames, and finite-difference checks
//! that take the gradient to check as an argument (so a wrong one can be
//! shown to fail).
#![allow(dead_code)]

use nalgebra::{Rotation3, Unit, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rod::{RodSpec, Stiffness, System};

pub type V3 = Vector3<f64>;

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn unit(rng: &mut StdRng) -> V3 {
    loop {
        let v = V3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n < 1.0 {
            return v / n;
        }
    }
}

pub fn rotate(axis: &V3, angle: f64, v: &V3) -> V3 {
    Rotation3::from_axis_angle(&Unit::new_normalize(*axis), angle) * v
}

pub fn arr(v: &V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A random curved rod: n edges of length ≈ `edge_len`, turning up to
/// `max_turn` rad per vertex, random directors and θ spread over ±`theta_spread`.
pub fn random_rod(
    rng: &mut StdRng,
    n: usize,
    edge_len: f64,
    max_turn: f64,
    theta_spread: f64,
    stiffness: Stiffness,
) -> RodSpec {
    let mut t = unit(rng);
    let mut p = V3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let mut positions = vec![arr(&p)];
    let mut rest = Vec::new();
    for _ in 0..n {
        let axis = t.cross(&unit(rng));
        t = rotate(&axis, rng.gen_range(0.0..max_turn), &t).normalize();
        let l = edge_len * rng.gen_range(0.8..1.2);
        p += t * l;
        positions.push(arr(&p));
        rest.push(l * rng.gen_range(0.9..1.1));
    }
    let phase: f64 = rng.gen_range(0.0..6.0);
    let theta = (0..n)
        .map(|j| theta_spread * (phase + 0.7 * j as f64).sin() + rng.gen_range(-0.3..0.3))
        .collect();
    let directors = (0..n).map(|_| arr(&unit(rng))).collect();
    RodSpec {
        positions,
        theta,
        directors,
        rest_lengths: rest,
        stiffness,
        rest_curvature: None,
        rest_twist: None,
        vertex_loads: None,
        reference_twist: None,
    }
}

/// Moves x far from the sources: edge j of each rod is turned by up to
/// `max_turn_deg` (growing along the rod, about a random axis) plus noise,
/// lengths change by ±10 %, and θ moves by up to ±`dtheta`.
pub fn perturb(
    sys: &System,
    x: &[f64],
    rng: &mut StdRng,
    max_turn_deg: f64,
    dtheta: f64,
) -> Vec<f64> {
    let mut y = x.to_vec();
    for r in 0..sys.n_rods() {
        let n = sys.n_edges(r);
        let pi = |v: usize| sys.position_index(r, v);
        let chord = V3::from_column_slice(&x[pi(n)..pi(n) + 3])
            - V3::from_column_slice(&x[pi(0)..pi(0) + 3]);
        // ⟂ the chord, so that most tangents really turn by about the full angle
        let axis = chord.cross(&unit(rng)).normalize();
        let mut p = V3::new(x[pi(0)], x[pi(0) + 1], x[pi(0) + 2]) + unit(rng) * 0.1;
        y[pi(0)..pi(0) + 3].copy_from_slice(&arr(&p));
        for j in 0..n {
            let a = V3::new(x[pi(j)], x[pi(j) + 1], x[pi(j) + 2]);
            let b = V3::new(x[pi(j + 1)], x[pi(j + 1) + 1], x[pi(j + 1) + 2]);
            let e = b - a;
            let ang = max_turn_deg.to_radians() * (0.3 + 0.7 * j as f64 / (n - 1) as f64);
            let mut e2 = rotate(&axis, ang, &e);
            e2 = rotate(&e2.cross(&unit(rng)), rng.gen_range(0.0..0.15), &e2);
            p += e2 * rng.gen_range(0.9..1.1);
            y[pi(j + 1)..pi(j + 1) + 3].copy_from_slice(&arr(&p));
        }
        for j in 0..n {
            y[sys.theta_index(r, j)] += rng.gen_range(-dtheta..dtheta);
        }
    }
    y
}

/// Result of a finite-difference check.
#[derive(Debug, Clone, Copy)]
pub struct FdReport {
    /// ‖g_fd − g‖ / ‖g‖ at the best step.
    pub rel_err: f64,
    pub step: f64,
}

pub const STEPS: [f64; 11] = [
    1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8,
];

/// Central differences of `f` at `x` for every variable, for each step of
/// [`STEPS`]; returns the best relative error against `grad`.
pub fn fd_check(f: impl Fn(&[f64]) -> f64, x: &[f64], grad: &[f64]) -> FdReport {
    let gn = grad.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        gn > 0.0,
        "gradient under test is zero: the check would be vacuous"
    );
    let mut best = FdReport {
        rel_err: f64::INFINITY,
        step: 0.0,
    };
    let mut y = x.to_vec();
    for &h in &STEPS {
        let mut err2 = 0.0;
        for k in 0..x.len() {
            y[k] = x[k] + h;
            let fp = f(&y);
            y[k] = x[k] - h;
            let fm = f(&y);
            y[k] = x[k];
            let d = (fp - fm) / (2.0 * h) - grad[k];
            err2 += d * d;
        }
        let e = err2.sqrt() / gn;
        if e < best.rel_err {
            best = FdReport {
                rel_err: e,
                step: h,
            };
        }
    }
    best
}

/// Same for a vector function `f: x → R^m` against a dense Jacobian
/// (row-major m × n), with the Frobenius norm.
pub fn fd_check_jacobian(
    f: impl Fn(&[f64]) -> Vec<f64>,
    x: &[f64],
    jac: &[f64],
    m: usize,
) -> FdReport {
    let n = x.len();
    let jn = jac.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(jn > 0.0);
    let mut best = FdReport {
        rel_err: f64::INFINITY,
        step: 0.0,
    };
    let mut y = x.to_vec();
    for &h in &STEPS {
        let mut err2 = 0.0;
        for k in 0..n {
            y[k] = x[k] + h;
            let fp = f(&y);
            y[k] = x[k] - h;
            let fm = f(&y);
            y[k] = x[k];
            for r in 0..m {
                let d = (fp[r] - fm[r]) / (2.0 * h) - jac[r * n + k];
                err2 += d * d;
            }
        }
        let e = err2.sqrt() / jn;
        if e < best.rel_err {
            best = FdReport {
                rel_err: e,
                step: h,
            };
        }
    }
    best
}

pub fn stiff(b11: f64, b22: f64, beta: f64, stretch: f64) -> Stiffness {
    Stiffness {
        b11,
        b22,
        beta,
        stretch,
    }
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

/// Random rest curvatures (±0.3), rest twists (±0.5) and vertex loads (±`load` N) on
/// `spec`, so that every term of the energy is away from its rest value.
pub fn random_rest_state(spec: &mut RodSpec, rng: &mut StdRng, load: f64) {
    let n = spec.rest_lengths.len();
    spec.rest_curvature = Some(
        (0..n - 1)
            .map(|_| std::array::from_fn(|_| rng.gen_range(-0.3..0.3)))
            .collect(),
    );
    spec.rest_twist = Some((0..n - 1).map(|_| rng.gen_range(-0.5..0.5)).collect());
    spec.vertex_loads = Some(
        (0..=n)
            .map(|_| std::array::from_fn(|_| rng.gen_range(-load..load)))
            .collect(),
    );
}

/// Two random rods (10 and 8 edges) and a configuration strongly perturbed
/// from their sources: the constraint tests' system.
pub fn two_rods(seed: u64) -> (System, Vec<f64>) {
    let mut rng = rng(seed);
    let mut sys = System::new();
    for n in [10, 8] {
        sys.add_rod(random_rod(
            &mut rng,
            n,
            0.25,
            0.5,
            3.0,
            stiff(1.0, 1.0, 1.0, 0.0),
        ))
        .unwrap();
    }
    let x0 = sys.initial_x();
    let x = perturb(&sys, &x0, &mut rng, 100.0, 2.0);
    (sys, x)
}

/// Best relative (Frobenius) error of `h` against central differences of `grad`.
pub fn hessian_fd_error(grad: impl Fn(&[f64]) -> Vec<f64>, x: &[f64], h: &[f64]) -> f64 {
    let n = x.len();
    let hn = h.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        hn > 0.0,
        "Hessian under test is zero: the check would be vacuous"
    );
    let mut best = f64::INFINITY;
    let mut y = x.to_vec();
    for &step in &STEPS {
        let mut err2 = 0.0;
        for k in 0..n {
            y[k] = x[k] + step;
            let gp = grad(&y);
            y[k] = x[k] - step;
            let gm = grad(&y);
            y[k] = x[k];
            for r in 0..n {
                let d = (gp[r] - gm[r]) / (2.0 * step) - h[r * n + k];
                err2 += d * d;
            }
        }
        best = best.min(err2.sqrt() / hn);
    }
    best
}
