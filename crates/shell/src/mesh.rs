//! Panel mid-surface meshes.
//!
//! A panel is a strip of width `w` around a rod centreline. Its mesh lies on
//! the ruled surface through the rod's own vertices, x(s) + u·m₁(s), and has
//! `2k+1` rows of vertices running along the panel, evenly spaced across the
//! width; the middle row (row `k`) is the centreline, through every rod
//! vertex. Rows alternate between *regular* rows (vertices at s = j·h) and
//! *staggered* rows (vertices at s = (j+½)·h, plus one vertex at each end so
//! the panel ends are straight cross-sections), s being arc length. Rows are
//! w/(2k) ≈ √3/2·h apart, so the triangles are near-equilateral: the hinge
//! energy is isotropic on such meshes, while a quad split grid is ~3× too
//! stiff in twist.
//!
//! Several panels live in one [`ShellMesh`]: vertex arrays are concatenated
//! and each triangle carries its panel id. The rest state of a strip is the
//! flat panel, laid in the plane z = 0 with rest coordinates (s, u, 0): s is
//! the arc length of the meshed centreline (so a developable rod shape is
//! unstrained), u the distance across.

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
#[derive(Debug, Clone, PartialEq)]
pub struct StripOptions {
    /// Target mesh edge length h (m). Default: the rod's rest edge length
    /// L/n. The number of rows across the width is the smallest that keeps
    /// equilateral triangles no longer than h; h is then set by the row
    /// spacing (rows √3/2·h apart) and rounded to divide L evenly, so the
    /// mesh is never (noticeably) coarser than asked.
    pub edge_length: Option<f64>,
    /// Rest length L of the flat panel (m). Default: the arc length of the
    /// smooth centreline through the rod's vertices (which then carries no
    /// membrane strain; it exceeds the polyline's length by O(φ²/24) per rod
    /// edge turning by φ). Another value scales the rest state uniformly.
    pub rest_length: Option<f64>,
    /// How many rod edges at each end are clamped: every mesh vertex up to
    /// the column nearest rod vertex `clamp_edges` (from either end) is a
    /// support vertex. 1 (default) matches the rod stages, which fix vertices
    /// 0, 1, n−1, n and the end frames. 0 keeps only the end cross-sections.
    pub clamp_edges: usize,
    /// Minimum number of vertex rows across the width (odd, ≥ 3; default 5).
    /// Bending accuracy depends on it: a cantilever strip of 3 rows deflects
    /// ~13 % more than beam theory, 5 rows ~3 %, 7 rows ~2 %.
    pub min_rows: usize,
    /// Rod vertices that must be mesh vertices of the centreline (e.g. the
    /// coupled vertices of overlaps). The panel ends and the ends of the
    /// clamped edges always are; between these anchors the mesh segments
    /// are equal, as near the equilateral edge as a whole number of them
    /// allows, so the triangles' aspect stays within h_eq/(2·span) of 1.
    pub anchors: Vec<usize>,
}

impl Default for StripOptions {
    fn default() -> Self {
        StripOptions {
            edge_length: None,
            rest_length: None,
            clamp_edges: 1,
            min_rows: 5,
            anchors: Vec::new(),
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
    /// Rest arc length s of every rod vertex along the panel (m), n+1 of them.
    pub rod_vertex_s: Vec<f64>,
    /// Aspect h/h_eq of the longest interior segment (1 = equilateral).
    pub max_aspect: f64,
    /// Aspect h/h_eq of the shortest interior segment.
    pub min_aspect: f64,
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
    /// strip panel `panel`: the rod vertex itself if it was an anchor (see
    /// [`StripOptions::anchors`]), else the nearest one along the panel.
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
        // The centreline vertex nearest in rest arc length (exact at anchors).
        let s = lay.rod_vertex_s[rod_vertex];
        let rest = &self.rest;
        let j = p.centreline.partition_point(|&v| rest[v].x < s);
        let best = [j.saturating_sub(1), j.min(lay.segments)]
            .into_iter()
            .min_by(|&a, &b| {
                (rest[p.centreline[a]].x - s)
                    .abs()
                    .total_cmp(&(rest[p.centreline[b]].x - s).abs())
            })
            .unwrap_or(0);
        Ok(p.centreline[best])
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

/// The smooth centreline through the rod's own vertices and its width
/// direction: the cubic Hermite (Catmull–Rom) curve through x₀…xₙ with
/// one-sided tangents at the ends, and m₁ blended between edge midpoints
/// (where it is the rod's material frame of that edge), so that at a rod
/// vertex it is the mean of the two adjacent edges' m₁, made normal to the
/// tangent. A polyline would put all of the rod's curvature into the hinges
/// at its vertices, whose hinge energy is then the smooth value times (rod
/// edge / mesh edge). The mesh samples this ruled surface at equal *arc
/// length* and takes that arc length as the flat rest state, so a
/// developable rod shape (planar elastica: a cylinder) is meshed with no
/// membrane strain; sampling at equal curve parameter, with the polyline's
/// length as rest length, stretched the planar elastica by up to 16 % of its
/// bending energy.
struct RodCurve<'a> {
    x: &'a [V3],
    m1: &'a [V3],
    tangent: Vec<V3>,
}

/// 4-point Gauss–Legendre nodes and weights on [0, 1].
const GAUSS4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
    (0.330_009_478_207_571_9, 0.326_072_577_431_273_07),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
];

impl<'a> RodCurve<'a> {
    fn new(x: &'a [V3], m1: &'a [V3]) -> Self {
        let n = m1.len();
        // Clamped C² cubic spline: end tangents along the end edges (the
        // rods clamp them), interior tangents from the tridiagonal system
        // T₍ᵢ₋₁₎ + 4Tᵢ + T₍ᵢ₊₁₎ = 3(x₍ᵢ₊₁₎ − x₍ᵢ₋₁₎) (Thomas algorithm). A
        // Catmull–Rom curve is only C¹: its curvature jumps at the vertices,
        // and where the rod's weak-axis curvature changes fast under strong
        // twist the jumps tilt it into the width direction, straining the
        // panel's edges in-plane (up to 2 % on the gridshell).
        let mut tangent = vec![V3::zeros(); n + 1];
        tangent[0] = x[1] - x[0];
        tangent[n] = x[n] - x[n - 1];
        if n >= 2 {
            let m = n - 1; // unknowns T₁ … Tₙ₋₁
            let mut c = vec![0.0; m];
            let mut d = vec![V3::zeros(); m];
            for r in 0..m {
                let i = r + 1;
                let mut rhs = (x[i + 1] - x[i - 1]) * 3.0;
                if i == 1 {
                    rhs -= tangent[0];
                }
                if i == n - 1 {
                    rhs -= tangent[n];
                }
                let (cp, dp) = if r == 0 {
                    (0.0, V3::zeros())
                } else {
                    (c[r - 1], d[r - 1])
                };
                let denom = 4.0 - cp;
                c[r] = 1.0 / denom;
                d[r] = (rhs - dp) / denom;
            }
            for r in (0..m).rev() {
                let next = if r + 1 < m {
                    tangent[r + 2]
                } else {
                    V3::zeros()
                };
                tangent[r + 1] = d[r] - next * c[r];
            }
        }
        RodCurve { x, m1, tangent }
    }

    /// Point and derivative d/df on rod edge j at local parameter f ∈ [0, 1].
    fn eval(&self, j: usize, f: f64) -> (V3, V3) {
        let (x0, x1) = (self.x[j], self.x[j + 1]);
        let (t0, t1) = (self.tangent[j], self.tangent[j + 1]);
        let (f2, f3) = (f * f, f * f * f);
        let c = x0 * (2.0 * f3 - 3.0 * f2 + 1.0)
            + t0 * (f3 - 2.0 * f2 + f)
            + x1 * (-2.0 * f3 + 3.0 * f2)
            + t1 * (f3 - f2);
        let dc = x0 * (6.0 * f2 - 6.0 * f)
            + t0 * (3.0 * f2 - 4.0 * f + 1.0)
            + x1 * (-6.0 * f2 + 6.0 * f)
            + t1 * (3.0 * f2 - 2.0 * f);
        (c, dc)
    }

    /// Arc length of edge j from f = 0 to f = b (composite Gauss–Legendre;
    /// the speed of a cubic is smooth, so 8 panels of 4 points are exact to
    /// round-off at mesh scale).
    fn arc(&self, j: usize, b: f64) -> f64 {
        const PANELS: usize = 8;
        let w = b / PANELS as f64;
        let mut s = 0.0;
        for p in 0..PANELS {
            for (g, wt) in GAUSS4 {
                s += wt * w * self.eval(j, (p as f64 + g) * w).1.norm();
            }
        }
        s
    }

    /// Local parameter f on edge j at arc length `target` from the edge's
    /// start (Newton steps safeguarded by bisection; the speed is positive).
    fn param_at(&self, j: usize, target: f64, total: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut f = (target / total).clamp(0.0, 1.0);
        for _ in 0..60 {
            let r = self.arc(j, f) - target;
            if r.abs() <= 1e-14 * total {
                break;
            }
            if r > 0.0 {
                hi = f;
            } else {
                lo = f;
            }
            let speed = self.eval(j, f).1.norm();
            let newton = f - r / speed;
            f = if speed > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
        }
        f
    }

    /// Point and unit width direction on edge j at local parameter f.
    fn frame(&self, j: usize, f: f64) -> (V3, V3) {
        let n = self.m1.len();
        let sigma = j as f64 + f;
        let (c, dc) = self.eval(j, f);
        let m = if sigma <= 0.5 || n == 1 {
            self.m1[0]
        } else if sigma >= n as f64 - 0.5 {
            self.m1[n - 1]
        } else {
            let t = sigma - 0.5;
            let i = (t.floor() as usize).min(n - 2);
            let g = t - i as f64;
            self.m1[i] * (1.0 - g) + self.m1[i + 1] * g
        };
        let dn = dc.norm();
        let m = if dn > 0.0 {
            let t = dc / dn;
            m - t * t.dot(&m)
        } else {
            m
        };
        let nm = m.norm();
        (c, if nm > 1e-12 { m / nm } else { self.m1[j] })
    }
}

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
    for (j, e) in x.windows(2).enumerate() {
        if (e[1] - e[0]).norm() <= 0.0 {
            return Err(ShellError::InvalidInput(format!(
                "centreline edge {j} has zero length"
            )));
        }
    }
    if let Some(l) = opts.rest_length {
        if !(l.is_finite() && l > 0.0) {
            return Err(ShellError::InvalidInput(format!(
                "rest length must be positive, got {l}"
            )));
        }
    }
    let curve = RodCurve::new(x, &m1);
    let edge_arc: Vec<f64> = (0..n).map(|j| curve.arc(j, 1.0)).collect();
    let arc_length: f64 = edge_arc.iter().sum();
    // Rest arc lengths are the curve's own (scaled to `rest_length` if the
    // caller asks for another flat length, e.g. a pre-stressed panel).
    let scale = opts.rest_length.map_or(1.0, |l| l / arc_length);
    let length = arc_length * scale;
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
    let k = k_min;
    let h_eq = w / (k as f64 * 3f64.sqrt());
    let row_spacing = w / (2 * k) as f64;
    let rows = 2 * k + 1;
    // Anchors: rod vertices that are mesh columns. Between two of them the
    // segments are equal and as near h_eq as a whole number allows: the
    // hinges are anisotropic on isosceles meshes (per 1 % of h/h_eq,
    // bending along the panel moves by about +1.3 % and twist by −2.3 %),
    // so the aspect is what the calibration (docs/shell-calibration.md)
    // holds at 1, instead of a whole number of segments per rod edge, which
    // left up to 14 % (or up to 6× the vertices to do better).
    let clamp = opts.clamp_edges.min(n);
    let mut anchors = vec![0, n];
    for &a in &opts.anchors {
        if a > n {
            return Err(ShellError::InvalidInput(format!(
                "anchor {a} is not a rod vertex (0..={n})"
            )));
        }
        anchors.push(a);
    }
    anchors.sort_unstable();
    anchors.dedup();
    let mut vertex_s = Vec::with_capacity(n + 1);
    vertex_s.push(0.0);
    for &arc in &edge_arc {
        vertex_s.push(vertex_s.last().copied().unwrap_or(0.0) + arc);
    }
    // Half-columns (curve arc length): regular rows take the even ones,
    // staggered rows the odd ones; each is a ruling of the surface.
    let mut half_s = vec![0.0];
    let (mut max_aspect, mut min_aspect) = (0.0f64, f64::INFINITY);
    for pair in anchors.windows(2) {
        let (sa, sb) = (vertex_s[pair[0]], vertex_s[pair[1]]);
        let m = (((sb - sa) * scale / h_eq).round() as usize).max(1);
        if half_s.len() + 2 * m > 20_000_001 {
            return Err(ShellError::InvalidInput(format!(
                "edge length {target} is too small for length {length}"
            )));
        }
        let aspect = (sb - sa) * scale / (m as f64 * h_eq);
        max_aspect = max_aspect.max(aspect);
        min_aspect = min_aspect.min(aspect);
        for q in 1..=2 * m {
            half_s.push(sa + (sb - sa) * q as f64 / (2 * m) as f64);
        }
    }
    let segments = (half_s.len() - 1) / 2;
    let mut edge = 0;
    let col_frame: Vec<(V3, V3)> = half_s
        .iter()
        .map(|&sc| {
            while edge + 1 < n && vertex_s[edge + 1] <= sc {
                edge += 1;
            }
            let local = sc - vertex_s[edge];
            let f = if local <= 0.0 {
                0.0
            } else {
                curve.param_at(edge, local, edge_arc[edge])
            };
            curve.frame(edge, f)
        })
        .collect();
    let col_s: Vec<f64> = half_s.iter().map(|v| v * scale).collect();
    let last = col_s.len() - 1;
    // The clamped rod edges end at the column nearest to their end vertex
    // (not an anchor: a one-edge span would hold an isosceles row of
    // triangles at each support).
    let nearest_col = |target: f64| {
        (0..=segments)
            .map(|j| col_s[2 * j])
            .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()))
            .unwrap_or(0.0)
    };
    let (clamp_lo, clamp_hi) = if clamp == 0 {
        (0.0, length)
    } else {
        (
            nearest_col(vertex_s[clamp] * scale),
            nearest_col(vertex_s[n - clamp] * scale),
        )
    };

    // Row layouts: (half-column, u) of each vertex.
    let mut place: Vec<(usize, f64)> = Vec::new();
    let mut row_start = Vec::with_capacity(rows);
    for r in 0..rows {
        row_start.push(place.len());
        let u = -w / 2.0 + r as f64 * row_spacing;
        let regular = (r as isize - k as isize) % 2 == 0;
        if regular {
            place.extend((0..=segments).map(|j| (2 * j, u)));
        } else {
            place.push((0, u));
            place.extend((0..segments).map(|j| (2 * j + 1, u)));
            place.push((last, u));
        }
    }
    let rest: Vec<V3> = place
        .iter()
        .map(|&(c, u)| V3::new(col_s[c], u, 0.0))
        .collect();
    let positions: Vec<V3> = place
        .iter()
        .map(|&(c, u)| {
            let (p, m) = col_frame[c];
            p + m * u
        })
        .collect();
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
    let centreline: Vec<usize> = (0..=segments).map(|j| row_start[k] + j).collect();
    // Supports: the vertices over the first and last `clamp_edges` rod edges.
    let tol = 1e-9 * length;
    let supports: Vec<usize> = place
        .iter()
        .enumerate()
        .filter(|(_, &(c, _))| col_s[c] <= clamp_lo + tol || col_s[c] >= clamp_hi - tol)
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
            edge_length: length / segments as f64,
            rod_edges: n,
            rod_vertex_s: vertex_s.iter().map(|v| v * scale).collect(),
            max_aspect,
            min_aspect,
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
