//! Factorises KKT matrices that Ipopt wrote (`IPOPT_WRITE_MAT=1` with
//! `linear_solver pardiso`: files `<prefix>_<iter>-<count>.iajaa`) and prints,
//! per file, the dimension, entries of L, rows held back by the ordering,
//! inertia, perturbed pivots, the fastest of 20 factorisations (`IAJAA_REPS`
//! sets how many: 1 and N under callgrind give one factorisation's
//! instructions as the difference) and the solve's refinement steps and
//! relative residual.
//!
//!     cargo run -p interlace-kkt --release --example iajaa -- FILE...

use kkt::KktLdlt;

fn main() {
    for path in std::env::args().skip(1) {
        let text = std::fs::read_to_string(&path).expect("readable file");
        let mut it = text.split_whitespace();
        let mut int = || {
            it.next()
                .expect("more numbers")
                .parse::<f64>()
                .expect("a number")
        };
        let n = int() as usize;
        let nnz = int() as usize;
        let row_ptr: Vec<usize> = (0..=n).map(|_| int() as usize - 1).collect();
        let col_idx: Vec<usize> = (0..nnz).map(|_| int() as usize - 1).collect();
        let values: Vec<f64> = (0..nnz).map(|_| int()).collect();
        let rhs: Vec<f64> = (0..n).map(|_| int()).collect();
        if let Ok(rows) = std::env::var("IAJAA_ORDER") {
            let (fwd, _) =
                kkt::ordering::order(n, &row_ptr, &col_idx, &values, &vec![false; n]).unwrap();
            let mut pos = vec![0; n];
            for (k, &v) in fwd.iter().enumerate() {
                pos[v] = k;
            }
            for row in rows.split(',').map(|r| r.parse::<usize>().unwrap()) {
                let nb: Vec<String> = (0..n)
                    .flat_map(|i| (row_ptr[i]..row_ptr[i + 1]).map(move |p| (i, p)))
                    .filter(|&(i, p)| (i == row) != (col_idx[p] == row))
                    .map(|(i, p)| if i == row { col_idx[p] } else { i })
                    .map(|u| format!("{u}@{}", pos[u]))
                    .collect();
                println!("  {row}@{}: {}", pos[row], nb.join(" "));
            }
        }
        let mut ldlt = KktLdlt::analyse(n, &row_ptr, &col_idx, &values).expect("analysis");
        // The fastest of IAJAA_REPS (20) factorisations (a shared machine).
        let reps: usize = std::env::var("IAJAA_REPS").map_or(20, |r| r.parse().expect("a number"));
        let mut factor_us = f64::INFINITY;
        let mut inertia = None;
        for _ in 0..reps {
            let t = std::time::Instant::now();
            inertia = Some(ldlt.factorize(&values).expect("factorisation"));
            factor_us = factor_us.min(t.elapsed().as_secs_f64() * 1e6);
        }
        let inertia = inertia.expect("factorised");
        let mut x = rhs.clone();
        let steps = ldlt.solve_in_place(&mut x).expect("solve");
        // residual of the symmetric matrix given by its upper triangle
        let mut r = rhs.clone();
        for i in 0..n {
            for p in row_ptr[i]..row_ptr[i + 1] {
                let j = col_idx[p];
                r[i] -= values[p] * x[j];
                if i != j {
                    r[j] -= values[p] * x[i];
                }
            }
        }
        if std::env::var_os("IAJAA_ROWS").is_some() {
            for &row in ldlt.perturbed_rows() {
                let entries: Vec<String> = (0..n)
                    .flat_map(|i| (row_ptr[i]..row_ptr[i + 1]).map(move |p| (i, p)))
                    .filter(|&(i, p)| i == row || col_idx[p] == row)
                    .map(|(i, p)| {
                        format!(
                            "{}:{:.3e}",
                            if i == row { col_idx[p] } else { i },
                            values[p]
                        )
                    })
                    .collect();
                println!("  row {row}: {}", entries.join(" "));
            }
        }
        let norm = |v: &[f64]| v.iter().map(|a| a.abs()).fold(0.0, f64::max);
        println!(
            "{path}: n {n} nnz {nnz} L {} held {} +{} -{} perturbed {} factor {factor_us:.0} us refinement {steps} residual {:.1e}",
            ldlt.factor_nnz(),
            ldlt.held_back(),
            inertia.positive,
            inertia.negative,
            inertia.perturbed,
            norm(&r) / norm(&rhs).max(1e-300)
        );
    }
}
