//! Every (vertex, triangle of another panel) pair closer than a reach, with
//! its exact distance: the shell stage's checks of the faces (the smallest
//! face gap, the places thinner than the half-thicknesses, the supports too
//! close) and its contact rows, on any positions.
//!
//! A uniform grid (sorted cell keys, no hashing): each triangle filed by its
//! centroid's cell, each vertex looking into the 27 cells around its own,
//! and the exact distance ([`super::point_triangle::closest_weights`])
//! decides. The contact model's
//! BVH ([`super::broad`]) is built for the simulation's own positions and
//! margins; this query is for any positions, masks and reach, once.

use super::point_triangle::{closest_weights, weighted};
use crate::error::ShellError;
use crate::vec3::{norm, sub, P3};

/// The inputs both queries take: one panel per triangle, a finite reach
/// ≥ 0, finite positions.
fn check_query(
    name: &str,
    x: &[P3],
    triangles: &[[usize; 3]],
    triangle_panels: &[usize],
    reach: f64,
) -> Result<(), ShellError> {
    let bad = |what: String| Err(ShellError::InvalidInput(format!("{name}: {what}")));
    if triangle_panels.len() != triangles.len() {
        return bad(format!(
            "{} triangle panels for {} triangles",
            triangle_panels.len(),
            triangles.len()
        ));
    }
    if !(reach.is_finite() && reach >= 0.0) {
        return bad(format!("reach must be finite and >= 0, got {reach}"));
    }
    if x.iter().any(|p| p.iter().any(|c| !c.is_finite())) {
        return bad("a vertex position is not finite".into());
    }
    Ok(())
}

/// Pairs (vertex, triangle) with the vertex's panel different from the
/// triangle's and the distance below `reach`, sorted, and their distances.
/// A vertex's panel is that of the triangles it is a corner of (a vertex of
/// no triangle is in no pair). `vertex_mask` / `triangle_mask` (when given,
/// one flag per vertex / triangle) keep the pairs of a selected vertex and a
/// selected triangle.
pub fn near_pairs(
    x: &[P3],
    triangles: &[[usize; 3]],
    triangle_panels: &[usize],
    reach: f64,
    vertex_mask: Option<&[bool]>,
    triangle_mask: Option<&[bool]>,
) -> Result<(Vec<[usize; 2]>, Vec<f64>), ShellError> {
    check_query("near_pairs", x, triangles, triangle_panels, reach)?;
    let bad = |what: String| Err(ShellError::InvalidInput(format!("near_pairs: {what}")));
    if vertex_mask.is_some_and(|m| m.len() != x.len()) {
        return bad(format!(
            "vertex mask of {} for {} vertices",
            vertex_mask.map_or(0, |m| m.len()),
            x.len()
        ));
    }
    if triangle_mask.is_some_and(|m| m.len() != triangles.len()) {
        return bad(format!(
            "triangle mask of {} for {} triangles",
            triangle_mask.map_or(0, |m| m.len()),
            triangles.len()
        ));
    }
    let mut panel = vec![usize::MAX; x.len()];
    for (t, tri) in triangles.iter().enumerate() {
        for &v in tri {
            if v >= x.len() {
                return bad(format!("triangle {t} has vertex {v} of {}", x.len()));
            }
            panel[v] = triangle_panels[t];
        }
    }
    let keep_t = |t: usize| triangle_mask.is_none_or(|m| m[t]);
    // Each kept triangle filed once, by its centroid's cell; with cells of side
    // reach + the largest centroid-to-corner distance, a vertex within reach of
    // a triangle has the centroid within one cell of its own.
    let centroid = |tri: &[usize; 3]| {
        let (a, b, c) = (x[tri[0]], x[tri[1]], x[tri[2]]);
        [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0)
    };
    let kept: Vec<usize> = (0..triangles.len()).filter(|&t| keep_t(t)).collect();
    let mut radius: f64 = 0.0;
    for &t in &kept {
        let g = centroid(&triangles[t]);
        for &v in &triangles[t] {
            radius = radius.max(norm(sub(x[v], g)));
        }
    }
    let side = (reach + radius).max(f64::MIN_POSITIVE);
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in x {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    // cells counted from one below the lowest point, so every neighbour is >= 0
    let cell = |p: &P3| [0, 1, 2].map(|k| ((p[k] - lo[k]) / side).floor() as i64 + 1);
    let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / side).floor() as i64 + 3);
    if dims.iter().map(|&d| d as f64).product::<f64>() >= i64::MAX as f64 {
        return bad(format!(
            "reach {reach} too small for the extent of the mesh"
        ));
    }
    let key = |c: [i64; 3]| (c[0] * dims[1] + c[1]) * dims[2] + c[2];
    let mut filed: Vec<(i64, u32)> = kept
        .iter()
        .map(|&t| (key(cell(&centroid(&triangles[t]))), t as u32))
        .collect();
    filed.sort_unstable();
    let mut pairs = Vec::new();
    let mut distances = Vec::new();
    let mut found: Vec<(u32, f64)> = Vec::new();
    for (v, p) in x.iter().enumerate() {
        if panel[v] == usize::MAX || vertex_mask.is_some_and(|m| !m[v]) {
            continue;
        }
        let c = cell(p);
        found.clear();
        for di in -1..=1 {
            for dj in -1..=1 {
                // the three cells along the last axis are contiguous keys
                let k0 = key([c[0] + di, c[1] + dj, c[2] - 1]);
                let from = filed.partition_point(|&(k, _)| k < k0);
                let to = filed.partition_point(|&(k, _)| k <= k0 + 2);
                for &(_, t) in &filed[from..to] {
                    let tri = &triangles[t as usize];
                    if triangle_panels[t as usize] == panel[v] {
                        continue;
                    }
                    let (a, b, c) = (x[tri[0]], x[tri[1]], x[tri[2]]);
                    let (w, _) = closest_weights(*p, a, b, c);
                    let d = norm(sub(*p, weighted(w, a, b, c)));
                    if d < reach {
                        found.push((t, d));
                    }
                }
            }
        }
        found.sort_unstable_by_key(|&(t, _)| t);
        for &(t, d) in &found {
            pairs.push([v, t as usize]);
            distances.push(d);
        }
    }
    Ok((pairs, distances))
}

/// Every pair of edges of different panels closer than `reach`, each once,
/// with its exact segment distance: the edge–edge half of the distance
/// between two panels' mid-surfaces, which the vertex–triangle pairs of
/// [`near_pairs`] miss where an edge crosses another panel's edge or ridge
/// (there the closest points are inside both edges). Returns the pairs as
/// their four vertices (a₀, a₁, b₀, b₁), a₀ < a₁, b₀ < b₁, edge a the
/// lower of the two, sorted, and their distances.
pub fn near_edge_pairs(
    x: &[P3],
    triangles: &[[usize; 3]],
    triangle_panels: &[usize],
    reach: f64,
) -> Result<(Vec<[usize; 4]>, Vec<f64>), ShellError> {
    check_query("near_edge_pairs", x, triangles, triangle_panels, reach)?;
    let bad = |what: String| Err(ShellError::InvalidInput(format!("near_edge_pairs: {what}")));
    let mut edges: Vec<([usize; 2], usize)> = Vec::with_capacity(3 * triangles.len());
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            if a >= x.len() || b >= x.len() {
                return bad(format!("triangle {t} has a vertex past {}", x.len()));
            }
            edges.push(([a.min(b), a.max(b)], triangle_panels[t]));
        }
    }
    edges.sort_unstable();
    edges.dedup();
    let mid = |e: &[usize; 2]| [0, 1, 2].map(|k| 0.5 * (x[e[0]][k] + x[e[1]][k]));
    let half = edges
        .iter()
        .map(|(e, _)| 0.5 * norm(sub(x[e[0]], x[e[1]])))
        .fold(0.0, f64::max);
    // Two edges within reach have their midpoints within reach + both half
    // lengths: with cells that side, within one cell of each other.
    let side = (reach + 2.0 * half).max(f64::MIN_POSITIVE);
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (e, _) in &edges {
        let m = mid(e);
        for k in 0..3 {
            lo[k] = lo[k].min(m[k]);
            hi[k] = hi[k].max(m[k]);
        }
    }
    let cell = |p: &P3| [0, 1, 2].map(|k| ((p[k] - lo[k]) / side).floor() as i64 + 1);
    let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / side).floor() as i64 + 3);
    if edges.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    if dims.iter().map(|&d| d as f64).product::<f64>() >= i64::MAX as f64 {
        return bad(format!(
            "reach {reach} too small for the extent of the mesh"
        ));
    }
    let key = |c: [i64; 3]| (c[0] * dims[1] + c[1]) * dims[2] + c[2];
    let mut filed: Vec<(i64, u32)> = edges
        .iter()
        .enumerate()
        .map(|(i, (e, _))| (key(cell(&mid(e))), i as u32))
        .collect();
    filed.sort_unstable();
    let mut found: Vec<([usize; 4], f64)> = Vec::new();
    for (i, (e, panel)) in edges.iter().enumerate() {
        let c = cell(&mid(e));
        for di in -1..=1 {
            for dj in -1..=1 {
                let k0 = key([c[0] + di, c[1] + dj, c[2] - 1]);
                let from = filed.partition_point(|&(k, _)| k < k0);
                let to = filed.partition_point(|&(k, _)| k <= k0 + 2);
                for &(_, j) in &filed[from..to] {
                    let (f, other) = &edges[j as usize];
                    if (j as usize) <= i || other == panel {
                        continue;
                    }
                    let d =
                        super::edge_edge::segment_distance(&[x[e[0]], x[e[1]], x[f[0]], x[f[1]]]);
                    if d < reach {
                        found.push(([e[0], e[1], f[0], f[1]], d));
                    }
                }
            }
        }
    }
    found.sort_unstable_by_key(|p| p.0);
    Ok(found.into_iter().unzip())
}

#[cfg(test)]
mod edge_tests {
    use super::*;

    #[test]
    fn two_crossed_edges_of_different_panels_are_found_with_their_distance() {
        // two triangles, one per panel, whose long edges cross 0.01 apart in z
        // with no vertex near the crossing
        let x = vec![
            [-1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, -1.0, 0.01],
            [0.0, 1.0, 0.01],
            [1.0, 0.0, 0.01],
        ];
        let tris = [[0, 1, 2], [3, 4, 5]];
        let (pairs, d) = near_edge_pairs(&x, &tris, &[0, 1], 0.02).unwrap();
        let i = pairs
            .iter()
            .position(|p| *p == [0, 1, 3, 4])
            .expect("the crossing pair");
        assert!((d[i] - 0.01).abs() < 1e-12, "{}", d[i]);
        // every pair found is of different panels and within reach; the same
        // panel's edges never
        assert!(d.iter().all(|&d| d < 0.02));
        let (none, _) = near_edge_pairs(&x, &tris, &[0, 0], 0.02).unwrap();
        assert!(none.is_empty());
    }

    #[test]
    fn the_grid_finds_what_all_pairs_find() {
        let mut seed = 7u64;
        let mut r = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let x: Vec<P3> = (0..90).map(|_| [r(), r(), 0.3 * r()]).collect();
        let tris: Vec<[usize; 3]> = (0..30).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect();
        let panels: Vec<usize> = (0..30).map(|t| t % 3).collect();
        let reach = 0.15;
        let (pairs, d) = near_edge_pairs(&x, &tris, &panels, reach).unwrap();
        let mut brute = Vec::new();
        for (t, a) in tris.iter().enumerate() {
            for (u, b) in tris.iter().enumerate().skip(t + 1) {
                if panels[t] == panels[u] {
                    continue;
                }
                for i in 0..3 {
                    for j in 0..3 {
                        let e = [a[i].min(a[(i + 1) % 3]), a[i].max(a[(i + 1) % 3])];
                        let f = [b[j].min(b[(j + 1) % 3]), b[j].max(b[(j + 1) % 3])];
                        let dd = crate::contact::edge_edge::segment_distance(&[
                            x[e[0]], x[e[1]], x[f[0]], x[f[1]],
                        ]);
                        if dd < reach {
                            brute.push(([e[0], e[1], f[0], f[1]], dd));
                        }
                    }
                }
            }
        }
        brute.sort_unstable_by_key(|p| p.0);
        assert!(!brute.is_empty());
        assert_eq!(pairs, brute.iter().map(|p| p.0).collect::<Vec<_>>());
        for (a, b) in d.iter().zip(&brute) {
            assert!((a - b.1).abs() < 1e-15);
        }
    }
}
