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
    let bad = |what: String| Err(ShellError::InvalidInput(format!("near_pairs: {what}")));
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
    if x.iter().any(|p| p.iter().any(|c| !c.is_finite())) {
        return bad("a vertex position is not finite".into());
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
