//! A second, independent oracle: the energy written out once more, naively
//! and generically, straight from physics.md §2, and differentiated in
//! forward mode with num-dual (the bending's vertex frame built as its
//! definition says: transported, then turned by half the twist). It must
//! agree with System's value and analytic gradient to rounding.
#![allow(clippy::needless_range_loop)] // index loops read like the formulas

mod common;
use common::*;
use num_dual::{Dual64, DualNum};
use rod::{RodSpec, System};

type T3<T> = [T; 3];

fn c<T: DualNum<f64> + Copy>(v: f64) -> T {
    T::from(v)
}
fn sub<T: DualNum<f64> + Copy>(a: T3<T>, b: T3<T>) -> T3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add<T: DualNum<f64> + Copy>(a: T3<T>, b: T3<T>) -> T3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale<T: DualNum<f64> + Copy>(a: T3<T>, s: T) -> T3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot<T: DualNum<f64> + Copy>(a: T3<T>, b: T3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross<T: DualNum<f64> + Copy>(a: T3<T>, b: T3<T>) -> T3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn lift<T: DualNum<f64> + Copy>(a: &[f64; 3]) -> T3<T> {
    [c(a[0]), c(a[1]), c(a[2])]
}
/// P(a → b) v.
fn transport<T: DualNum<f64> + Copy>(a: T3<T>, b: T3<T>, v: T3<T>) -> T3<T> {
    let k = cross(a, b);
    let cs = dot(a, b);
    add(
        add(scale(v, cs), cross(k, v)),
        scale(k, dot(k, v) / (cs + c::<T>(1.0))),
    )
}

struct Oracle {
    spec: RodSpec,
    src_t: Vec<[f64; 3]>,
    src_d1: Vec<[f64; 3]>,
    refs: Vec<f64>,
}

impl Oracle {
    fn new(spec: RodSpec) -> Self {
        let p = &spec.positions;
        let n = spec.theta.len();
        let mut src_t = vec![];
        let mut src_d1 = vec![];
        for j in 0..n {
            let e = V3::from_column_slice(&p[j + 1]) - V3::from_column_slice(&p[j]);
            let t = e.normalize();
            let d = V3::from_column_slice(&spec.directors[j]);
            src_t.push(arr(&t));
            src_d1.push(arr(&(d - t * t.dot(&d)).normalize()));
        }
        let refs = (1..n)
            .map(|i| {
                let u = transport::<f64>(src_t[i - 1], src_t[i], src_d1[i - 1]);
                dot(src_t[i], cross(u, src_d1[i])).atan2(dot(u, src_d1[i]))
            })
            .collect();
        Self {
            spec,
            src_t,
            src_d1,
            refs,
        }
    }

    /// Total energy of the rod from its block of variables.
    fn energy<T: DualNum<f64> + Copy>(&self, xr: &[T]) -> T {
        let s = &self.spec;
        let n = s.theta.len();
        let x = |v: usize| [xr[3 * v], xr[3 * v + 1], xr[3 * v + 2]];
        let th = |j: usize| xr[3 * (n + 1) + j];
        let mut t = vec![];
        let mut m1 = vec![];
        let mut m2 = vec![];
        let mut d1 = vec![];
        let mut len = vec![];
        for j in 0..n {
            let e = sub(x(j + 1), x(j));
            let l = dot(e, e).sqrt();
            let tj = scale(e, l.recip());
            let dj = transport(lift(&self.src_t[j]), tj, lift(&self.src_d1[j]));
            let d2 = cross(tj, dj);
            let (sn, cs) = th(j).sin_cos();
            m1.push(add(scale(dj, cs), scale(d2, sn)));
            m2.push(sub(scale(d2, cs), scale(dj, sn)));
            t.push(tj);
            d1.push(dj);
            len.push(l);
        }
        let st = s.stiffness;
        let mut energy = c::<T>(0.0);
        for i in 1..n {
            let lbar = s.rest_lengths[i - 1] + s.rest_lengths[i];
            let e0 = sub(x(i), x(i - 1));
            let e1 = sub(x(i + 1), x(i));
            let kb = scale(
                cross(e0, e1),
                c::<T>(2.0) / (len[i - 1] * len[i] + dot(e0, e1)),
            );
            let u = transport(t[i - 1], t[i], d1[i - 1]);
            let raw = dot(t[i], cross(u, d1[i])).atan2(dot(u, d1[i]));
            let tau = std::f64::consts::TAU;
            let shift = tau * ((self.refs[i - 1] - raw.re()) / tau).round();
            let m = th(i) - th(i - 1) + raw + shift;
            // The vertex frame: edge i−1's material frame transported to t¹ and
            // turned by m/2 about it; the rest curvature is the halves' mean.
            let pm1 = transport(t[i - 1], t[i], m1[i - 1]);
            let (sh, ch) = (m * 0.5).sin_cos();
            let vm1 = add(scale(pm1, ch), scale(cross(t[i], pm1), sh));
            let vm2 = cross(t[i], vm1);
            let rest = s.rest_curvature.as_ref().map_or([0.0; 4], |v| v[i - 1]);
            let w1 = dot(kb, vm2) - c::<T>(0.5 * (rest[0] + rest[2]));
            let w2 = -dot(kb, vm1) - c::<T>(0.5 * (rest[1] + rest[3]));
            energy += (w1 * w1 * st.b11 + w2 * w2 * st.b22) / lbar;
            let mbar = s.rest_twist.as_ref().map_or(0.0, |v| v[i - 1]);
            energy += (m - mbar) * (m - mbar) * st.beta / lbar;
        }
        for j in 0..n {
            let strain = len[j] / s.rest_lengths[j] - 1.0;
            energy += strain * strain * (0.5 * st.stretch * s.rest_lengths[j]);
        }
        if let Some(f) = &s.vertex_loads {
            for (v, fv) in f.iter().enumerate() {
                energy -= dot(lift(fv), x(v));
            }
        }
        energy
    }
}

#[test]
fn forward_mode_dual_numbers_agree_with_the_analytic_gradient() {
    for seed in [21, 22] {
        let mut rng = rng(seed);
        let mut sys = System::new();
        let mut oracles = vec![];
        for n in [7, 5] {
            let mut spec = random_rod(&mut rng, n, 0.3, 0.6, 3.0, stiff(2.0, 0.3, 0.7, 20.0));
            random_rest_state(&mut spec, &mut rng, 5.0);
            oracles.push(Oracle::new(spec.clone()));
            sys.add_rod(spec).unwrap();
        }
        let x0 = sys.initial_x();
        let x = perturb(&sys, &x0, &mut rng, 100.0, 3.0);
        let mut g = vec![0.0; sys.n_vars()];
        let e = sys.energy_gradient(&x, &mut g).unwrap();

        let mut e_or = 0.0;
        let mut g_or = vec![0.0; sys.n_vars()];
        for (r, o) in oracles.iter().enumerate() {
            let off = sys.rod_offset(r);
            let nv = 4 * sys.n_edges(r) + 3;
            let xr = &x[off..off + nv];
            e_or += o.energy::<f64>(xr);
            for k in 0..nv {
                let xd: Vec<Dual64> = (0..nv)
                    .map(|q| {
                        let d = Dual64::from_re(xr[q]);
                        if q == k {
                            d.derivative()
                        } else {
                            d
                        }
                    })
                    .collect();
                g_or[off + k] = o.energy(&xd).eps;
            }
        }
        assert!(
            rel(e.total, e_or) < 1e-12,
            "energy {} vs oracle {}",
            e.total,
            e_or
        );
        let num: f64 = g
            .iter()
            .zip(&g_or)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let den: f64 = g_or.iter().map(|a| a * a).sum::<f64>().sqrt();
        assert!(
            num / den < 1e-11,
            "gradient differs from the dual-number oracle: {:e}",
            num / den
        );
    }
}
