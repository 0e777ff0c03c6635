//! Panel mid-surface meshes.
//!
//! A panel is a strip of width `w` around a rod centreline. Its mesh has
//! `2k+1` rows of vertices running along the panel, evenly spaced across the
//! width; the middle row (row `k`) is the centreline. Rows alternate between
//! *regular* rows (vertices at s = j·h) and *staggered* rows (vertices at
//! s = (j+½)·h, plus one vertex at each end so the panel ends are straight
//! cross-sections). Neighbouring rows are √3/2·h apart, so the triangles are
//! near-equilateral: the hinge energy is isotropic on such meshes, while a
//! quad split grid is ~3× too stiff in twist (physics.md §4).
//!
//! Several panels live in one [`ShellMesh`]: vertex arrays are concatenated
//! and each triangle carries its panel id. The rest state of a strip is the
//! flat panel of the rod's rest length, laid in the plane z = 0 with
//! rest coordinates (s, u, 0), s along the panel and u across.

use crate::error::ShellError;
use nalgebra::Vector3;
use std::collections::HashMap;

/// 3-vector of f64, the coordinate type of the kernel.
pub type V3 = Vector3<f64>;

/// A rod result to mesh: centreline vertices x₀…xₙ and the per-edge width
/// direction m₁ (material frame), both in metres / unit vectors.
#[derive(Debug, Clone, Copy)]
pub struct RodStrip<'a> {
    /// Centreline vertices, n+1 of them.
    pub centreline: &'a [V3],
    /// Width direction m₁ of each edge, n of them (normalised here).
    pub m1: &'a [V3],
    /// Panel width w (m).
    pub width: f64,
}

/// Resolution and bookkeeping options of [`ShellMesh::add_strip`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripOptions {
    /// Target mesh edge length h (m). Default: the rod's rest edge length
    /// L/n. The number of rows across the width is the smallest that keeps
    /// equilateral triangles no longer than h; h is then set by the row
    /// spacing (rows √3/2·h apart) and rounded to divide L evenly, so the
    /// mesh is never (noticeably) coarser than asked.
    pub edge_length: Option<f64>,
    /// Rest length L of the flat panel (m). Default: the length of the
    /// centreline polyline (the rods keep their edge lengths, so both agree).
    pub rest_length: Option<f64>,
    /// How many rod edges at each end are clamped: every mesh vertex with
    /// rest arc length s ≤ clamp_edges·L/n (or ≥ L − clamp_edges·L/n) is a
    /// support vertex. 1 (default) matches the rod stages, which fix vertices
    /// 0, 1, n−1, n and the end frames. 0 keeps only the end cross-sections.
    pub clamp_edges: usize,
    /// Minimum number of vertex rows across the width (odd, ≥ 3; default 5).
    /// Bending accuracy depends on it: a cantilever strip of 3 rows deflects
    /// ~13 % more than beam theory, 5 rows ~3 %, 7 rows ~2 %.
    pub min_rows: usize,
}

impl Default for StripOptions {
    fn default() -> Self {
        StripOptions {
            edge_length: None,
            rest_length: None,
            clamp_edges: 1,
            min_rows: 5,
        }
    }
}

/// Layout of a strip panel (absent for meshes brought by the caller).
#[derive(Debug, Clone, PartialEq)]
pub struct StripLayout {
    /// Rest length L (m).
    pub rest_length: f64,
    /// Width w (m).
    pub width: f64,
    /// Number of vertex rows across the width (odd).
    pub rows: usize,
    /// Number of segments h along the panel on a regular row.
    pub segments: usize,
    /// Mesh edge length along the panel (m).
    pub edge_length: f64,
    /// Number of edges n of the rod the strip was built from.
    pub rod_edges: usize,
}

/// Bookkeeping of one panel inside a [`ShellMesh`].
#[derive(Debug, Clone, PartialEq)]
pub struct PanelInfo {
    /// First global vertex id of the panel.
    pub vertex_offset: usize,
    /// Number of vertices of the panel.
    pub vertex_count: usize,
    /// First global triangle id of the panel.
    pub triangle_offset: usize,
    /// Number of triangles of the panel.
    pub triangle_count: usize,
    /// Global ids of the middle-row vertices from the panel's start to its
    /// end (the centreline). Empty for caller meshes.
    pub centreline: Vec<usize>,
    /// Global ids of the support vertices (end cross-sections and the rows
    /// over the clamped rod edges). Empty for caller meshes.
    pub supports: Vec<usize>,
    /// Strip layout, `None` for caller meshes.
    pub strip: Option<StripLayout>,
}

/// All panels of one simulation: current positions, rest positions,
/// triangles and their panel ids.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShellMesh {
    positions: Vec<V3>,
    rest: Vec<V3>,
    triangles: Vec<[usize; 3]>,
    triangle_panel: Vec<usize>,
    panels: Vec<PanelInfo>,
}

fn finite(v: &V3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

impl ShellMesh {
    /// An empty mesh; add panels with [`ShellMesh::add_strip`] or
    /// [`ShellMesh::add_mesh`].
    pub fn new() -> Self {
        Self::default()
    }

    /// Current (initial) vertex positions.
    pub fn positions(&self) -> &[V3] {
        &self.positions
    }
    /// Rest vertex positions (flat panels for strips).
    pub fn rest_positions(&self) -> &[V3] {
        &self.rest
    }
    /// Triangles (global vertex ids, counter-clockwise about the panel's m₂).
    pub fn triangles(&self) -> &[[usize; 3]] {
        &self.triangles
    }
    /// Panel id of every triangle.
    pub fn triangle_panels(&self) -> &[usize] {
        &self.triangle_panel
    }
    /// Panel bookkeeping.
    pub fn panels(&self) -> &[PanelInfo] {
        &self.panels
    }
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
    /// Panel id of every vertex.
    pub fn vertex_panels(&self) -> Vec<usize> {
        let mut out = vec![0; self.positions.len()];
        for (k, p) in self.panels.iter().enumerate() {
            for v in &mut out[p.vertex_offset..p.vertex_offset + p.vertex_count] {
                *v = k;
            }
        }
        out
    }

    /// Replaces the current positions (e.g. with a simulation's result).
    pub fn set_positions(&mut self, positions: &[V3]) -> Result<(), ShellError> {
        if positions.len() != self.positions.len() {
            return Err(ShellError::InvalidInput(format!(
                "expected {} positions, got {}",
                self.positions.len(),
                positions.len()
            )));
        }
        if !positions.iter().all(finite) {
            return Err(ShellError::NonFinite {
                what: "positions".into(),
            });
        }
        self.positions.copy_from_slice(positions);
        Ok(())
    }

    /// All support vertices of all strip panels.
    pub fn support_vertices(&self) -> Vec<usize> {
        self.panels
            .iter()
            .flat_map(|p| p.supports.iter().copied())
            .collect()
    }

    /// Adds a caller-built mesh as one panel. `rest` defaults to `positions`.
    /// Triangles use panel-local vertex ids. Returns the panel id.
    pub fn add_mesh(
        &mut self,
        positions: &[V3],
        rest: Option<&[V3]>,
        triangles: &[[usize; 3]],
    ) -> Result<usize, ShellError> {
        if positions.is_empty() || triangles.is_empty() {
            return Err(ShellError::EmptyMesh);
        }
        let rest = rest.unwrap_or(positions);
        if rest.len() != positions.len() {
            return Err(ShellError::InvalidInput(format!(
                "rest has {} vertices, positions {}",
                rest.len(),
                positions.len()
            )));
        }
        if !positions.iter().all(finite) {
            return Err(ShellError::NonFinite {
                what: "mesh positions".into(),
            });
        }
        if !rest.iter().all(finite) {
            return Err(ShellError::NonFinite {
                what: "mesh rest positions".into(),
            });
        }
        for t in triangles {
            for &v in t {
                if v >= positions.len() {
                    return Err(ShellError::IndexOutOfRange {
                        index: v,
                        len: positions.len(),
                    });
                }
            }
        }
        let voff = self.positions.len();
        let toff = self.triangles.len();
        let panel = self.panels.len();
        self.positions.extend_from_slice(positions);
        self.rest.extend_from_slice(rest);
        self.triangles.extend(
            triangles
                .iter()
                .map(|t| [t[0] + voff, t[1] + voff, t[2] + voff]),
        );
        self.triangle_panel
            .extend(std::iter::repeat_n(panel, triangles.len()));
        self.panels.push(PanelInfo {
            vertex_offset: voff,
            vertex_count: positions.len(),
            triangle_offset: toff,
            triangle_count: triangles.len(),
            centreline: Vec::new(),
            supports: Vec::new(),
            strip: None,
        });
        Ok(panel)
    }

    /// Adds the mid-surface strip of a rod result as one panel; returns its id.
    pub fn add_strip(
        &mut self,
        rod: RodStrip<'_>,
        opts: &StripOptions,
    ) -> Result<usize, ShellError> {
        let strip = build_strip(rod, opts)?;
        let voff = self.positions.len();
        let panel = self.add_mesh(&strip.positions, Some(&strip.rest), &strip.triangles)?;
        let info = &mut self.panels[panel];
        info.centreline = strip.centreline.iter().map(|v| v + voff).collect();
        info.supports = strip.supports.iter().map(|v| v + voff).collect();
        info.strip = Some(strip.layout);
        Ok(panel)
    }

    /// Global id of the centreline vertex at rod vertex `rod_vertex` of
    /// strip panel `panel` (strips have a whole number of segments per rod
    /// edge, so it lies on the rod vertex).
    pub fn centreline_vertex(&self, panel: usize, rod_vertex: usize) -> Result<usize, ShellError> {
        let p = self
            .panels
            .get(panel)
            .ok_or_else(|| ShellError::InvalidInput(format!("no panel {panel}")))?;
        let lay = p
            .strip
            .as_ref()
            .ok_or_else(|| ShellError::InvalidInput(format!("panel {panel} is not a strip")))?;
        if rod_vertex > lay.rod_edges {
            return Err(ShellError::IndexOutOfRange {
                index: rod_vertex,
                len: lay.rod_edges + 1,
            });
        }
        let s = rod_vertex as f64 * lay.rest_length / lay.rod_edges as f64;
        let j = ((s / lay.edge_length).round() as usize).min(lay.segments);
        Ok(p.centreline[j])
    }

    /// Global id of the vertex nearest `point` in the current positions,
    /// restricted to one panel if given. `None` for an empty set.
    pub fn nearest_vertex(&self, point: &V3, panel: Option<usize>) -> Option<usize> {
        let range = match panel {
            Some(k) => {
                let p = self.panels.get(k)?;
                p.vertex_offset..p.vertex_offset + p.vertex_count
            }
            None => 0..self.positions.len(),
        };
        range
            .map(|i| (i, (self.positions[i] - point).norm_squared()))
            .filter(|(_, d)| d.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }
}

struct StripMesh {
    positions: Vec<V3>,
    rest: Vec<V3>,
    triangles: Vec<[usize; 3]>,
    centreline: Vec<usize>,
    supports: Vec<usize>,
    layout: StripLayout,
}

/// Centreline point and width direction at rod parameter σ ∈ [0, n]
/// (σ = n·s/L). The centreline is the cubic Hermite (Catmull–Rom) curve
/// through the rod vertices, with one-sided tangents at the ends: a
/// polyline would put all of the rod's curvature into the hinges at its
/// vertices, and the hinge energy of curvature concentrated there is the
/// smooth value times (rod edge / mesh edge) — 3× on the gridshell, whose
/// shells then started far from equilibrium. m₁ lives on edges, so it is
/// interpolated between edge midpoints (σ = j+½), held constant on the
/// first and last half edges, and made normal to the curve's tangent.
fn rod_frame_at(x: &[V3], m1: &[V3], sigma: f64) -> (V3, V3) {
    let n = m1.len();
    let sigma = sigma.clamp(0.0, n as f64);
    let j = (sigma.floor() as usize).min(n - 1);
    let f = sigma - j as f64;
    let tangent_at = |i: usize| -> V3 {
        if i == 0 {
            x[1] - x[0]
        } else if i == n {
            x[n] - x[n - 1]
        } else {
            (x[i + 1] - x[i - 1]) * 0.5
        }
    };
    let (t0, t1) = (tangent_at(j), tangent_at(j + 1));
    let (f2, f3) = (f * f, f * f * f);
    let c = x[j] * (2.0 * f3 - 3.0 * f2 + 1.0)
        + t0 * (f3 - 2.0 * f2 + f)
        + x[j + 1] * (-2.0 * f3 + 3.0 * f2)
        + t1 * (f3 - f2);
    let dc = x[j] * (6.0 * f2 - 6.0 * f)
        + t0 * (3.0 * f2 - 4.0 * f + 1.0)
        + x[j + 1] * (-6.0 * f2 + 6.0 * f)
        + t1 * (3.0 * f2 - 2.0 * f);
    let m = if sigma <= 0.5 || n == 1 {
        m1[0]
    } else if sigma >= n as f64 - 0.5 {
        m1[n - 1]
    } else {
        let t = sigma - 0.5;
        let i = (t.floor() as usize).min(n - 2);
        let g = t - i as f64;
        m1[i] * (1.0 - g) + m1[i + 1] * g
    };
    let dn = dc.norm();
    let m = if dn > 0.0 {
        let t = dc / dn;
        m - t * t.dot(&m)
    } else {
        m
    };
    let nm = m.norm();
    (c, if nm > 1e-12 { m / nm } else { m1[j] })
}

const EXTRA_ROWS: usize = 3;

fn build_strip(rod: RodStrip<'_>, opts: &StripOptions) -> Result<StripMesh, ShellError> {
    let x = rod.centreline;
    let n = rod.m1.len();
    if x.len() < 2 || n == 0 {
        return Err(ShellError::EmptyMesh);
    }
    if x.len() != n + 1 {
        return Err(ShellError::InvalidInput(format!(
            "centreline has {} vertices, so m1 needs {} edges (got {})",
            x.len(),
            x.len() - 1,
            n
        )));
    }
    if !x.iter().all(finite) {
        return Err(ShellError::NonFinite {
            what: "centreline".into(),
        });
    }
    if !rod.m1.iter().all(finite) {
        return Err(ShellError::NonFinite { what: "m1".into() });
    }
    if !(rod.width.is_finite() && rod.width > 0.0) {
        return Err(ShellError::InvalidInput(format!(
            "width must be positive, got {}",
            rod.width
        )));
    }
    let mut m1 = Vec::with_capacity(n);
    for (j, m) in rod.m1.iter().enumerate() {
        let nm = m.norm();
        if nm < 1e-12 {
            return Err(ShellError::InvalidInput(format!("m1 of edge {j} is zero")));
        }
        m1.push(m / nm);
    }
    let polyline: f64 = x.windows(2).map(|e| (e[1] - e[0]).norm()).sum();
    let length = opts.rest_length.unwrap_or(polyline);
    if !(length.is_finite() && length > 0.0) {
        return Err(ShellError::InvalidInput(format!(
            "rest length must be positive, got {length}"
        )));
    }
    let rod_edge = length / n as f64;
    let target = opts.edge_length.unwrap_or(rod_edge);
    if !(target.is_finite() && target > 0.0) {
        return Err(ShellError::InvalidInput(format!(
            "edge length must be positive, got {target}"
        )));
    }
    let w = rod.width;
    // k row intervals on each side of the centreline, spacing w/(2k) ≈ √3/2·h.
    let min_half = (opts.min_rows.max(3) - 1).div_ceil(2);
    // Smallest k whose equilateral edge w/(k√3) is not longer than the target.
    let k_min = ((w / (3f64.sqrt() * target) - 1e-9).ceil().max(1.0) as usize).max(min_half);
    if k_min > 10_000 {
        return Err(ShellError::InvalidInput(format!(
            "edge length {target} is too small for width {w}"
        )));
    }
    // A whole number of mesh segments per rod edge, so that every rod vertex
    // is a centreline vertex (the couplings sit on rod vertices; a mesh
    // vertex up to h/2 away would start them violated by centimetres), with
    // triangles near equilateral: from k_min up, the first k (at most 3
    // more) whose rounded segment count gives h within 14 % of the
    // equilateral edge, else the best of those. (Hinges are anisotropic on
    // isosceles meshes: per 1 % of h/h_eq, bending along the panel changes
    // by +1.3 % and twist by −2.3 %. Tighter would cost up to 6× the
    // vertices when the width is about two rod edges. Isosceles meshes are
    // markedly off in bending: a 3-row strip with h = row spacing deflects
    // ~30 % more than beam theory under its own weight, and an arc meshed at
    // h/h_eq = 1.44 carries 1.75× its bending energy.)
    let fit = |k: usize| {
        let h_eq = w / (k as f64 * 3f64.sqrt());
        let per_edge = ((rod_edge / h_eq).round() as usize).max(1);
        (k, per_edge, (rod_edge / per_edge as f64 / h_eq).ln().abs())
    };
    let mut best = fit(k_min);
    for k in k_min + 1..=k_min + EXTRA_ROWS {
        if best.2 <= 0.13 {
            break;
        }
        let f = fit(k);
        if f.2 < best.2 {
            best = f;
        }
    }
    let (k, per_edge, _) = best;
    let row_spacing = w / (2 * k) as f64;
    let segments = n.saturating_mul(per_edge);
    if segments > 10_000_000 {
        return Err(ShellError::InvalidInput(format!(
            "edge length {target} is too small for length {length}"
        )));
    }
    let h = length / segments as f64;
    let rows = 2 * k + 1;

    // Row layouts.
    let mut rest = Vec::new();
    let mut row_start = Vec::with_capacity(rows);
    for r in 0..rows {
        row_start.push(rest.len());
        let u = -w / 2.0 + r as f64 * row_spacing;
        let regular = (r as isize - k as isize) % 2 == 0;
        if regular {
            for j in 0..=segments {
                rest.push(V3::new(j as f64 * h, u, 0.0));
            }
        } else {
            rest.push(V3::new(0.0, u, 0.0));
            for j in 0..segments {
                rest.push(V3::new((j as f64 + 0.5) * h, u, 0.0));
            }
            rest.push(V3::new(length, u, 0.0));
        }
    }
    let mut triangles = Vec::new();
    let mut push_ccw = |a: usize, b: usize, c: usize, rest: &[V3]| {
        let e1 = rest[b] - rest[a];
        let e2 = rest[c] - rest[a];
        if e1.x * e2.y - e1.y * e2.x >= 0.0 {
            triangles.push([a, b, c]);
        } else {
            triangles.push([a, c, b]);
        }
    };
    for r in 0..rows - 1 {
        let regular_low = (r as isize - k as isize) % 2 == 0;
        let (reg, stag) = if regular_low {
            (row_start[r], row_start[r + 1])
        } else {
            (row_start[r + 1], row_start[r])
        };
        for j in 0..segments {
            push_ccw(reg + j, reg + j + 1, stag + j + 1, &rest);
        }
        for j in 0..=segments {
            push_ccw(reg + j, stag + j, stag + j + 1, &rest);
        }
    }
    let positions: Vec<V3> = rest
        .iter()
        .map(|p| {
            let (c, m) = rod_frame_at(x, &m1, p.x / length * n as f64);
            c + m * p.y
        })
        .collect();
    let centreline: Vec<usize> = (0..=segments).map(|j| row_start[k] + j).collect();
    let clamp = opts.clamp_edges as f64 * rod_edge;
    let tol = 1e-9 * length;
    let supports: Vec<usize> = rest
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x <= clamp + tol || p.x >= length - clamp - tol)
        .map(|(i, _)| i)
        .collect();
    Ok(StripMesh {
        positions,
        rest,
        triangles,
        centreline,
        supports,
        layout: StripLayout {
            rest_length: length,
            width: w,
            rows,
            segments,
            edge_length: h,
            rod_edges: n,
        },
    })
}

/// Edge/hinge connectivity of a [`ShellMesh`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Topology {
    /// Unique edges (lo, hi).
    pub edges: Vec<[usize; 2]>,
    /// The one or two triangles of each edge (`usize::MAX` = none).
    pub edge_triangles: Vec<[usize; 2]>,
    /// Edge ids of each triangle; edge k joins corners k and k+1.
    pub triangle_edges: Vec<[usize; 3]>,
    /// Hinges [x0, x1, x2, x3]: interior edge x0→x1 as traversed by the
    /// first triangle (x0, x1, x2); the second is (x1, x0, x3).
    pub hinges: Vec<[usize; 4]>,
    /// Triangles of each hinge (first, second).
    pub hinge_triangles: Vec<[usize; 2]>,
}

/// Marker for a missing triangle in [`Topology::edge_triangles`].
pub const NO_TRIANGLE: usize = usize::MAX;

impl Topology {
    /// Builds the connectivity; fails on out-of-range or repeated vertices,
    /// non-manifold edges and inconsistent orientation.
    pub fn build(vertex_count: usize, triangles: &[[usize; 3]]) -> Result<Self, ShellError> {
        let mut map: HashMap<(usize, usize), usize> = HashMap::with_capacity(triangles.len() * 2);
        let mut topo = Topology {
            triangle_edges: Vec::with_capacity(triangles.len()),
            ..Default::default()
        };
        // Direction (a→b with a<b ⇒ true) in which the first triangle runs the edge.
        let mut first_dir: Vec<bool> = Vec::new();
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                if v >= vertex_count {
                    return Err(ShellError::IndexOutOfRange {
                        index: v,
                        len: vertex_count,
                    });
                }
            }
            if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                return Err(ShellError::DegenerateTriangle { triangle: t });
            }
            let mut te = [0usize; 3];
            for k in 0..3 {
                let a = tri[k];
                let b = tri[(k + 1) % 3];
                let key = (a.min(b), a.max(b));
                let forward = a < b;
                match map.get(&key) {
                    None => {
                        let id = topo.edges.len();
                        map.insert(key, id);
                        topo.edges.push([key.0, key.1]);
                        topo.edge_triangles.push([t, NO_TRIANGLE]);
                        first_dir.push(forward);
                        te[k] = id;
                    }
                    Some(&id) => {
                        if topo.edge_triangles[id][1] != NO_TRIANGLE || first_dir[id] == forward {
                            return Err(ShellError::NonManifold {
                                edge: [key.0, key.1],
                            });
                        }
                        topo.edge_triangles[id][1] = t;
                        te[k] = id;
                    }
                }
            }
            topo.triangle_edges.push(te);
        }
        for (e, tris) in topo.edge_triangles.iter().enumerate() {
            if tris[1] == NO_TRIANGLE {
                continue;
            }
            let t0 = triangles[tris[0]];
            let t1 = triangles[tris[1]];
            let [lo, hi] = topo.edges[e];
            let (x0, x1) = if first_dir[e] { (lo, hi) } else { (hi, lo) };
            let x2 = t0
                .iter()
                .copied()
                .find(|&v| v != lo && v != hi)
                .unwrap_or(lo);
            let x3 = t1
                .iter()
                .copied()
                .find(|&v| v != lo && v != hi)
                .unwrap_or(lo);
            topo.hinges.push([x0, x1, x2, x3]);
            topo.hinge_triangles.push([tris[0], tris[1]]);
        }
        Ok(topo)
    }
}
