//! Factor, solve and inertia of KKT-shaped matrices against dense references.

use kkt::{ordering, KktError, KktLdlt};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A KKT matrix `[H, Jᵀ; J, −δ_c I]` of `chains` chains of `len` variables:
/// H banded (bandwidth 3, like a rod's bending stencil) with `shift` on its
/// diagonal, each constraint row coupling two or three neighbouring
/// variables, the constraint diagonal present and `-delta_c`.
struct Kkt {
    n: usize,
    m: usize,
    dense: DMatrix<f64>,
}

fn kkt(
    rng: &mut StdRng,
    chains: usize,
    len: usize,
    shift: f64,
    delta_c: f64,
    semidefinite: bool,
) -> Kkt {
    let nx = chains * len;
    let mut rows = Vec::new();
    for c in 0..chains {
        for i in (0..len - 2).step_by(2) {
            let v = c * len + i;
            let width = if rng.gen_bool(0.5) { 2 } else { 3 };
            rows.push(
                (v..v + width)
                    .map(|u| (u, rng.gen_range(-1.0..1.0)))
                    .collect::<Vec<_>>(),
            );
        }
    }
    let m = rows.len();
    let n = nx + m;
    let mut a = DMatrix::<f64>::zeros(n, n);
    for c in 0..chains {
        let base = c * len;
        if semidefinite {
            // Second differences: H = Dᵀ D, singular on the linear functions
            // (the constraints fix those, as edge lengths fix a rod's stretch).
            for i in 0..len - 2 {
                let d = [1.0, -2.0, 1.0];
                let w: f64 = rng.gen_range(0.5..2.0);
                for (p, dp) in d.iter().enumerate() {
                    for (q, dq) in d.iter().enumerate() {
                        a[(base + i + p, base + i + q)] += w * dp * dq;
                    }
                }
            }
        } else {
            for i in 0..len {
                for j in i..(i + 4).min(len) {
                    let v = rng.gen_range(-1.0..1.0) * if i == j { 3.0 } else { 1.0 };
                    a[(base + i, base + j)] = v;
                    a[(base + j, base + i)] = v;
                }
            }
        }
        for i in 0..len {
            a[(base + i, base + i)] += shift;
        }
    }
    for (r, row) in rows.iter().enumerate() {
        for &(u, v) in row {
            a[(nx + r, u)] = v;
            a[(u, nx + r)] = v;
        }
        a[(nx + r, nx + r)] = -delta_c;
    }
    Kkt { n, m, dense: a }
}

/// The upper triangle by rows, every diagonal entry present (as Ipopt gives it).
fn upper_csr(a: &DMatrix<f64>) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let n = a.nrows();
    let (mut ptr, mut idx, mut val) = (vec![0], Vec::new(), Vec::new());
    for i in 0..n {
        for j in i..n {
            if i == j || a[(i, j)] != 0.0 {
                idx.push(j);
                val.push(a[(i, j)]);
            }
        }
        ptr.push(idx.len());
    }
    (ptr, idx, val)
}

fn dense_inertia(a: &DMatrix<f64>) -> (usize, usize, f64) {
    let eig = SymmetricEigen::new(a.clone()).eigenvalues;
    let pos = eig.iter().filter(|&&e| e > 0.0).count();
    let smallest = eig.iter().map(|e| e.abs()).fold(f64::INFINITY, f64::min);
    (pos, eig.len() - pos, smallest)
}

fn check(k: &Kkt, rng: &mut StdRng) -> kkt::Inertia {
    let (ptr, idx, val) = upper_csr(&k.dense);
    let mut ldlt = KktLdlt::analyse(k.n, &ptr, &idx, &val).expect("analysis");
    let inertia = ldlt.factorize(&val).expect("factorisation");
    let (pos, neg, smallest) = dense_inertia(&k.dense);
    assert!(
        smallest > 1e-8,
        "the reference must be nonsingular ({smallest})"
    );
    assert_eq!(
        (inertia.positive, inertia.negative, inertia.perturbed),
        (pos, neg, 0)
    );
    let b = DVector::from_fn(k.n, |_, _| rng.gen_range(-1.0..1.0));
    let mut x = b.as_slice().to_vec();
    ldlt.solve_in_place(&mut x).expect("solve");
    let reference = k.dense.clone().lu().solve(&b).expect("nonsingular");
    let err = (DVector::from_vec(x) - &reference).amax() / reference.amax();
    assert!(err < 1e-9, "solution off by {err:.1e} (relative)");
    inertia
}

#[test]
fn random_kkt_matrices_factor_with_the_dense_inertia_and_solution() {
    let mut rng = StdRng::seed_from_u64(11);
    for trial in 0..40 {
        let chains = 1 + trial % 3;
        let shift: f64 = [0.0, 0.5, -0.5, 1e3][trial % 4];
        let semidefinite = trial % 2 == 0;
        let delta_c = if trial % 5 == 0 { 1e-9 } else { 0.0 };
        let k = kkt(
            &mut rng,
            chains,
            12 + trial % 7,
            if semidefinite { shift.abs() } else { shift },
            delta_c,
            semidefinite,
        );
        let inertia = check(&k, &mut rng);
        if semidefinite {
            // H ⪰ 0, J of full rank: exactly one negative pivot per constraint.
            assert_eq!(inertia.negative, k.m, "trial {trial}");
        }
    }
}

#[test]
fn indefinite_hessians_report_more_negative_pivots_than_constraints() {
    let mut rng = StdRng::seed_from_u64(3);
    let mut more = 0;
    for _ in 0..10 {
        let k = kkt(&mut rng, 2, 16, -2.0, 0.0, false);
        if check(&k, &mut rng).negative > k.m {
            more += 1;
        }
    }
    assert!(
        more >= 5,
        "a shift of −2 should make most of these Hessians indefinite on null(J)"
    );
}

#[test]
fn the_ordering_pairs_every_zero_diagonal_row_with_an_earlier_variable() {
    // Bridson's condition: at every point of the order at least as many
    // variables as constraint rows; without the pairing (two constraint rows
    // released by one variable) the leading block [h j₁ j₂; j₁ 0 0; j₂ 0 0]
    // is singular and the factorisation perturbs.
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..10 {
        let k = kkt(&mut rng, 3, 15, 0.0, 0.0, true);
        let (ptr, idx, val) = upper_csr(&k.dense);
        let (fwd, held) = ordering::order(k.n, &ptr, &idx, &val, &vec![false; k.n]).unwrap();
        assert!(held > 0, "AMD eliminates some constraint rows first");
        let mut sorted = fwd.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..k.n).collect::<Vec<_>>());
        let nx = k.n - k.m;
        let (mut vars, mut cons) = (0, 0);
        for &v in &fwd {
            if v < nx {
                vars += 1;
            } else {
                cons += 1;
                assert!(cons <= vars, "constraint row {v} before enough variables");
            }
        }
    }
}

#[test]
fn a_missing_diagonal_is_a_zero() {
    let mut rng = StdRng::seed_from_u64(8);
    let k = kkt(&mut rng, 2, 14, 1.0, 0.0, true);
    let (ptr, idx, val) = upper_csr(&k.dense);
    // Drop the explicit zero diagonals of the constraint rows.
    let (mut p2, mut i2, mut v2) = (vec![0], Vec::new(), Vec::new());
    for r in 0..k.n {
        for q in ptr[r]..ptr[r + 1] {
            if !(idx[q] == r && val[q] == 0.0) {
                i2.push(idx[q]);
                v2.push(val[q]);
            }
        }
        p2.push(i2.len());
    }
    let mut ldlt = KktLdlt::analyse(k.n, &p2, &i2, &v2).unwrap();
    let inertia = ldlt.factorize(&v2).unwrap();
    assert_eq!((inertia.negative, inertia.perturbed), (k.m, 0));
}

#[test]
fn rank_deficient_constraints_are_counted_as_perturbed_pivots() {
    // Two identical constraint rows: the matrix is singular, and a pivot that
    // is round-off of its column is perturbed (Ipopt then re-analyses once
    // and, on a second perturbation, takes the factor with refinement or
    // raises δ_c when the inertia is wrong).
    let mut rng = StdRng::seed_from_u64(2);
    let mut k = kkt(&mut rng, 1, 14, 1.0, 0.0, true);
    let (nx, n) = (k.n - k.m, k.n);
    for j in 0..nx {
        let v = k.dense[(nx, j)];
        k.dense[(nx + 1, j)] = v;
        k.dense[(j, nx + 1)] = v;
    }
    let (_, _, smallest) = dense_inertia(&k.dense);
    assert!(smallest < 1e-12, "the matrix is singular");
    let (ptr, idx, val) = upper_csr(&k.dense);
    let mut ldlt = KktLdlt::analyse(n, &ptr, &idx, &val).unwrap();
    let inertia = ldlt.factorize(&val).unwrap();
    assert!(inertia.perturbed >= 1, "{inertia:?}");
    assert_eq!(inertia.positive + inertia.negative, n);
    assert!(!ldlt.perturbed_rows().is_empty());
}

#[test]
fn the_same_analysis_serves_new_values() {
    let mut rng = StdRng::seed_from_u64(4);
    let k = kkt(&mut rng, 2, 14, 0.5, 0.0, true);
    let (ptr, idx, val) = upper_csr(&k.dense);
    let mut ldlt = KktLdlt::analyse(k.n, &ptr, &idx, &val).unwrap();
    // δₓ = 10: the same pattern, more positive pivots cannot appear (H ⪰ 0 already).
    let shifted: Vec<f64> = (0..k.n)
        .flat_map(|r| (ptr[r]..ptr[r + 1]).map(move |q| (r, q)))
        .map(|(r, q)| {
            if idx[q] == r && r < k.n - k.m {
                val[q] + 10.0
            } else {
                val[q]
            }
        })
        .collect();
    let mut dense = k.dense.clone();
    for r in 0..k.n - k.m {
        dense[(r, r)] += 10.0;
    }
    let inertia = ldlt.factorize(&shifted).unwrap();
    let (pos, neg, _) = dense_inertia(&dense);
    assert_eq!((inertia.positive, inertia.negative), (pos, neg));
    let b: Vec<f64> = (0..k.n).map(|i| (i as f64).sin()).collect();
    let mut x = b.clone();
    ldlt.solve_in_place(&mut x).unwrap();
    let reference = dense.lu().solve(&DVector::from_vec(b)).unwrap();
    assert!((DVector::from_vec(x) - &reference).amax() < 1e-9 * reference.amax());
}

#[test]
fn bad_input_is_refused_with_the_entry_named() {
    // A lower-triangle entry, an unsorted row, a short value array, NaN.
    let e = KktLdlt::analyse(2, &[0, 1, 2], &[0, 0], &[1.0, 1.0]).unwrap_err();
    assert!(
        matches!(&e, KktError::Pattern(msg) if msg.contains("row 1 has column 0")),
        "{e}"
    );
    let e = KktLdlt::analyse(2, &[0, 2, 3], &[1, 0, 1], &[1.0, 1.0, 1.0]).unwrap_err();
    assert!(
        matches!(&e, KktError::Pattern(msg) if msg.contains("not strictly increasing")),
        "{e}"
    );
    let e = KktLdlt::analyse(2, &[0, 2, 3], &[0, 1, 1], &[1.0]).unwrap_err();
    assert_eq!(
        e,
        KktError::Length {
            what: "matrix values",
            expected: 3,
            got: 1
        }
    );
    let mut ldlt = KktLdlt::analyse(2, &[0, 2, 3], &[0, 1, 1], &[1.0, 1.0, 0.0]).unwrap();
    assert_eq!(
        ldlt.factorize(&[1.0, f64::NAN, 0.0]).unwrap_err(),
        KktError::NotFinite { row: 0 }
    );
    // ±∞ too (the factorisation's finiteness pass), named by its row.
    assert_eq!(
        ldlt.factorize(&[1.0, f64::INFINITY, 0.0]).unwrap_err(),
        KktError::NotFinite { row: 0 }
    );
    assert_eq!(
        ldlt.factorize(&[1.0, 1.0, f64::NEG_INFINITY]).unwrap_err(),
        KktError::NotFinite { row: 1 }
    );
    // Huge finite values are not mistaken for non-finite ones.
    let mut huge = KktLdlt::analyse(2, &[0, 2, 3], &[0, 1, 1], &[1.0, 1.0, 0.0]).unwrap();
    let inertia = huge.factorize(&[1e300, 1e300, -1e300]).unwrap();
    assert_eq!((inertia.positive, inertia.negative), (1, 1));
    assert_eq!(
        ldlt.solve_in_place(&mut [1.0, 1.0]).unwrap_err(),
        KktError::NotFactorized
    );
    // [1 1; 1 0]: one pivot of each sign, the zero diagonal after its variable.
    let inertia = ldlt.factorize(&[1.0, 1.0, 0.0]).unwrap();
    assert_eq!(
        (inertia.positive, inertia.negative, inertia.perturbed),
        (1, 1, 0)
    );
    let mut x = [1.0, 2.0];
    ldlt.solve_in_place(&mut x).unwrap();
    assert_eq!(x, [2.0, -1.0]);
}

#[test]
fn a_straight_chain_with_parallel_edge_rows_factors_without_perturbation() {
    // Consecutive edge rows of a straight rod at 45° are parallel and every
    // entry is dominant: two of them paired with the two coordinates of one
    // vertex would make a singular leading block (the pairing rule and the
    // analysis' trial factorisation with its re-ordering guard against it).
    let mut rng = StdRng::seed_from_u64(9);
    for len in [8usize, 13, 21, 34] {
        let nx = 2 * len;
        let edges = len - 2; // the edges after the clamped first one
        let clamps = 4; // vertices 0 and 1 fixed
        let (m, n) = (edges + clamps, nx + edges + clamps);
        let mut a = DMatrix::<f64>::zeros(n, n);
        for c in 0..2 {
            for i in 0..len - 2 {
                let w = rng.gen_range(0.5..2.0);
                let d = [1.0, -2.0, 1.0];
                for p in 0..3 {
                    for q in 0..3 {
                        a[(2 * (i + p) + c, 2 * (i + q) + c)] += w * d[p] * d[q];
                    }
                }
            }
        }
        for e in 0..edges {
            let h = rng.gen_range(0.1..0.3);
            for (v, sign) in [(e + 1, -1.0), (e + 2, 1.0)] {
                for c in 0..2 {
                    a[(nx + e, 2 * v + c)] = sign * h;
                    a[(2 * v + c, nx + e)] = sign * h;
                }
            }
        }
        for k in 0..clamps {
            a[(nx + edges + k, k)] = 1.0;
            a[(k, nx + edges + k)] = 1.0;
        }
        let k = Kkt { n, m, dense: a };
        let inertia = check(&k, &mut rng);
        assert_eq!(inertia.negative, m, "len {len}");
    }
}

#[test]
fn late_constraint_rows_follow_the_last_of_their_neighbours() {
    // What the analysis' re-ordering does to rows where a trial factorisation
    // perturbed: they stop pairing and wait for all their variables.
    let mut rng = StdRng::seed_from_u64(6);
    let k = kkt(&mut rng, 2, 15, 0.0, 0.0, true);
    let (ptr, idx, val) = upper_csr(&k.dense);
    let nx = k.n - k.m;
    let late: Vec<bool> = (0..k.n).map(|r| r >= nx && r % 2 == 0).collect();
    let (fwd, _) = ordering::order(k.n, &ptr, &idx, &val, &late).unwrap();
    let mut pos = vec![0; k.n];
    for (p, &v) in fwd.iter().enumerate() {
        pos[v] = p;
    }
    for r in (nx..k.n).filter(|&r| late[r]) {
        let last = (0..nx)
            .filter(|&u| k.dense[(r, u)] != 0.0)
            .map(|u| pos[u])
            .max()
            .unwrap();
        assert!(pos[r] > last, "late row {r} before one of its variables");
        assert!(
            pos[r] <= last + 2,
            "late row {r} not right after its last variable"
        );
    }
}
