//! The proximity query against brute force: every (vertex, triangle of
//! another panel) pair within reach, each distance exact, none missed.

mod common;

use common::{equilateral_lattice, rng, Rng64};
use rand::Rng;
use shell::contact::point_triangle::{closest_weights, weighted};
use shell::contact::proximity::near_pairs;
use shell::vec3::{norm, sub, P3};

/// Three crumpled lattice panels laid close over each other.
fn panels(r: &mut Rng64) -> (Vec<P3>, Vec<[usize; 3]>, Vec<usize>) {
    let (mut x, mut tris, mut tp) = (Vec::new(), Vec::new(), Vec::new());
    for p in 0..3 {
        let (v, t) = equilateral_lattice(9, 4, 0.1, 0.4 * p as f64);
        let base = x.len();
        for q in v {
            x.push([
                q.x + r.gen_range(-0.02..0.02),
                q.y + r.gen_range(-0.02..0.02),
                0.03 * p as f64 + r.gen_range(-0.03..0.03),
            ]);
        }
        for tri in t {
            tris.push(tri.map(|i| i + base));
            tp.push(p);
        }
    }
    (x, tris, tp)
}

fn distance(x: &[P3], p: usize, tri: &[usize; 3]) -> f64 {
    let (a, b, c) = (x[tri[0]], x[tri[1]], x[tri[2]]);
    let (w, _) = closest_weights(x[p], a, b, c);
    norm(sub(x[p], weighted(w, a, b, c)))
}

fn brute(
    x: &[P3],
    tris: &[[usize; 3]],
    tp: &[usize],
    reach: f64,
    vm: Option<&[bool]>,
    tm: Option<&[bool]>,
) -> Vec<([usize; 2], f64)> {
    let mut panel = vec![usize::MAX; x.len()];
    for (t, tri) in tris.iter().enumerate() {
        for &v in tri {
            panel[v] = tp[t];
        }
    }
    let mut out = Vec::new();
    for v in 0..x.len() {
        for (t, tri) in tris.iter().enumerate() {
            let selected = vm.is_none_or(|m| m[v]) && tm.is_none_or(|m| m[t]);
            if selected && tp[t] != panel[v] {
                let d = distance(x, v, tri);
                if d < reach {
                    out.push(([v, t], d));
                }
            }
        }
    }
    out
}

#[test]
fn every_pair_within_reach_is_found_with_its_exact_distance() {
    let mut r = rng(7);
    for case in 0..12 {
        let (x, tris, tp) = panels(&mut r);
        let reach = [0.01, 0.04, 0.1, 0.3][case % 4];
        let masks = case >= 6;
        let vm: Vec<bool> = (0..x.len()).map(|_| r.gen_bool(0.6)).collect();
        let tm: Vec<bool> = (0..tris.len()).map(|_| r.gen_bool(0.6)).collect();
        let (vm, tm) = if masks {
            (Some(vm.as_slice()), Some(tm.as_slice()))
        } else {
            (None, None)
        };
        let want = brute(&x, &tris, &tp, reach, vm, tm);
        let (pairs, d) = near_pairs(&x, &tris, &tp, reach, vm, tm).unwrap();
        assert!(
            reach < 0.04 || !want.is_empty(),
            "case {case}: the panels are meant to be close"
        );
        assert_eq!(
            pairs,
            want.iter().map(|w| w.0).collect::<Vec<_>>(),
            "case {case}"
        );
        for (got, w) in d.iter().zip(&want) {
            assert!(
                (got - w.1).abs() <= 1e-15,
                "case {case}: {got} against {}",
                w.1
            );
        }
    }
}

#[test]
fn a_vertex_is_never_paired_with_its_own_panel_nor_a_vertex_of_no_triangle() {
    let mut r = rng(3);
    let (mut x, tris, tp) = panels(&mut r);
    x.push(x[0]); // on top of panel 0's first vertex, in no triangle
    let (pairs, _) = near_pairs(&x, &tris, &tp, 1.0, None, None).unwrap();
    assert!(pairs.iter().all(|&[v, _]| v != x.len() - 1));
    let panel_of = |v: usize| tp[tris.iter().position(|t| t.contains(&v)).unwrap()];
    assert!(pairs.iter().all(|&[v, t]| panel_of(v) != tp[t]));
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let mut r = rng(5);
    let (x, tris, tp) = panels(&mut r);
    let err = |e: shell::ShellError| e.to_string();
    let e = near_pairs(&x, &tris, &tp[1..], 0.1, None, None).unwrap_err();
    assert!(err(e).contains("triangle panels"));
    let e = near_pairs(&x, &tris, &tp, f64::NAN, None, None).unwrap_err();
    assert!(err(e).contains("reach"));
    let e = near_pairs(&x, &tris, &tp, 0.1, Some(&[true]), None).unwrap_err();
    assert!(err(e).contains("vertex mask"));
    let e = near_pairs(&x[..5], &tris, &tp, 0.1, None, None).unwrap_err();
    assert!(err(e).contains("vertex"));
    let mut y = x.clone();
    y[3][1] = f64::INFINITY;
    let e = near_pairs(&y, &tris, &tp, 0.1, None, None).unwrap_err();
    assert!(err(e).contains("not finite"));
}
