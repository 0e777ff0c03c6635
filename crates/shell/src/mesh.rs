//! Panel mid-surface meshes.
//!
//! A panel is a strip of width `w` around a rod centreline. Its mesh lies on
//! the ruled surface x(s) + u·m₁(s) of the smooth ribbon the rod's edges and
//! material frames discretise (see [`RodCurve`]), and has `2k+1` rows of
//! vertices running along the panel, evenly spaced across the width; the
//! middle row (row `k`) is the centreline. Rows alternate between *regular* rows (vertices at s = j·h) and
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
use nalgebra::{Matrix3, Rotation3, Vector3};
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
    /// smooth centreline (which then carries no membrane strain; it is
    /// shorter than the rod's polyline by ≈ lφ²/12 per vertex turning by φ,
    /// the arcs rounding the vertices). Another value scales the rest state
    /// uniformly.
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
    /// Rod vertices that must be mesh columns (a centreline vertex in the
    /// middle of the arc rounding the rod vertex, ≈ lφ/8 inside it; e.g. the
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
    /// Rest arc length s of every rod vertex along the panel (m), n+1 of
    /// them: the middle of the arc that rounds the vertex.
    pub rod_vertex_s: Vec<f64>,
    /// Rest arc length of the rod's vertices and edge midpoints, 2n+1 of
    /// them (entry 2i is vertex i, 2i+1 the midpoint of edge i): a rod point
    /// (edge e, fraction f) is at the rest arc length interpolated linearly
    /// at 2(e + f) (the curve's pieces run from midpoint to midpoint).
    pub rod_s: Vec<f64>,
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

/// The smooth centreline and width direction of a rod: the shape the
/// discrete rod stands for, built from its edge frames (tangent tᵢ, m₁ᵢ,
/// m₂ᵢ = tᵢ × m₁ᵢ) rather than interpolated through its vertices.
///
/// A discrete rod is straight along each edge and turns and twists at the
/// vertices. The curve follows each clamped half end edge exactly and, from
/// the midpoint of edge j−1 to the midpoint of edge j, rotates the frame at a
/// constant rate in the material frame, from frame j−1 to frame j: the
/// rotation F₍ⱼ₋₁₎ᵀFⱼ = exp([ψ]×) split evenly along the piece. Its bending
/// part turns the tangent by the vertex's turning angle φ over the piece's
/// length lφ/(2 tan(φ/2)), so the curvature is the rod's own discrete
/// 2 tan(φ/2)/l; its twist part twists at the same time, so the width
/// direction keeps its angle to the curvature and the ribbon has the rod's
/// strong-axis curvature only (≈ 0 on the case studies), and the rows carry
/// only the helicoid's stretch. Interpolating m₁ between edges while a spline
/// through the vertices bends (the previous mesher) left the curvature
/// leaning into the width by up to ±sin(Δθ/2) of a vertex's twist Δθ: on the
/// gridshell at 25 edges (0.8 rad turning, 0.3 rad twist per edge) that is
/// in-plane bending with 1–3 % edge strain, three quarters of its excess
/// energy. A pure bend closes onto the next edge midpoint exactly (a
/// circular arc tangent to both edges there); twist and bend together do
/// not quite (the helix's chord leans along its axis by ~θ²/12 of the piece
/// length). Those closure errors are summed along the panel and removed by
/// one smooth (smoothstep) displacement over the interior pieces, so no
/// piece is kinked into the width; the clamped half edges stay exact. The
/// curve passes within that sum (0.7–12 mm on the case studies, ∝ l²) of the
/// edge midpoints and cuts the rod's corners by ≈ lφ/8.
struct RodCurve {
    /// Pieces: the first half edge, one per interior vertex, the last half edge.
    pieces: Vec<Piece>,
    /// Unit-speed parameter (length before the closure correction) at the
    /// start of every piece, and the total at the end (pieces + 1 values).
    start: Vec<f64>,
    /// Closure correction D applied as D·g(σ) with g the smoothstep from
    /// `ramp.0` to `ramp.1` (the interior pieces).
    closure: V3,
    ramp: (f64, f64),
}

/// A piece of [`RodCurve`]: frame rotating at constant body rate ψ/length.
struct Piece {
    origin: V3,
    frame: Matrix3<f64>,
    psi: V3,
    length: f64,
}

/// 4-point Gauss–Legendre nodes and weights on [0, 1].
const GAUSS4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
    (0.330_009_478_207_571_9, 0.326_072_577_431_273_07),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
];

/// exp(f[ψ]×)·v and ∫₀ᶠ exp(σ[ψ]×) dσ·v (Rodrigues; series for small angles).
fn rotate_and_integrate(psi: &V3, f: f64, v: &V3) -> (V3, V3) {
    let th = psi.norm();
    if th < 1e-6 {
        let k = psi.cross(v);
        let kk = psi.cross(&k);
        return (
            v + k * f + kk * (f * f / 2.0),
            v * f + k * (f * f / 2.0) + kk * (f * f * f / 6.0),
        );
    }
    let a = psi / th;
    let (k, along) = (a.cross(v), a * a.dot(v));
    let perp = v - along;
    let (s, c) = (f * th).sin_cos();
    let rot = perp * c + k * s + along;
    let int = perp * (s / th) + k * ((1.0 - c) / th) + along * f;
    (rot, int)
}

impl Piece {
    /// Point, derivative d/df and width direction at local parameter f ∈ [0, 1].
    fn eval(&self, f: f64) -> (V3, V3, V3) {
        let (t, int) = rotate_and_integrate(&self.psi, f, &V3::x());
        let (m1, _) = rotate_and_integrate(&self.psi, f, &V3::y());
        (
            self.origin + self.frame * int * self.length,
            self.frame * t * self.length,
            self.frame * m1,
        )
    }
}

impl RodCurve {
    /// `x`: the rod's vertices; `frames`: each edge's (t, m₁, m₂) as columns.
    fn new(x: &[V3], frames: &[Matrix3<f64>]) -> Self {
        let n = frames.len();
        let half = |j: usize| 0.5 * (x[j + 1] - x[j]).norm();
        let mut pieces = Vec::with_capacity(n + 1);
        pieces.push(Piece {
            origin: x[0],
            frame: frames[0],
            psi: V3::zeros(),
            length: half(0),
        });
        // Chain the pieces end to end; `target` is where each should end.
        let mut end = x[0] + frames[0].column(0) * half(0);
        for j in 1..n {
            let q = Rotation3::from_matrix_unchecked(frames[j - 1].transpose() * frames[j]);
            let psi = q.scaled_axis();
            let chord = frames[j - 1] * rotate_and_integrate(&psi, 1.0, &V3::x()).1;
            let target = 0.5 * (x[j + 1] - x[j - 1]);
            // Length whose chord best matches the rod's half edges (exact
            // for a pure bend: lφ/(2 tan(φ/2)) with equal edges).
            let length = target.dot(&chord) / chord.norm_squared();
            pieces.push(Piece {
                origin: end,
                frame: frames[j - 1],
                psi,
                length,
            });
            end += chord * length;
        }
        pieces.push(Piece {
            origin: end,
            frame: frames[n - 1],
            psi: V3::zeros(),
            length: half(n - 1),
        });
        end += frames[n - 1].column(0) * half(n - 1);
        let mut start = vec![0.0];
        for p in &pieces {
            start.push(start.last().copied().unwrap_or(0.0) + p.length);
        }
        let ramp = (start[1], start[n]);
        let closure = if ramp.1 > ramp.0 {
            x[n] - end
        } else {
            V3::zeros()
        };
        RodCurve {
            pieces,
            start,
            closure,
            ramp,
        }
    }

    /// Smoothstep g and dg/dσ of the closure correction.
    fn ramp(&self, sigma: f64) -> (f64, f64) {
        let (a, b) = self.ramp;
        if b <= a {
            return (0.0, 0.0);
        }
        let r = ((sigma - a) / (b - a)).clamp(0.0, 1.0);
        (r * r * (3.0 - 2.0 * r), 6.0 * r * (1.0 - r) / (b - a))
    }

    /// Point, derivative d/df and unit width direction (normal to the
    /// tangent) on piece j at local parameter f.
    fn eval(&self, j: usize, f: f64) -> (V3, V3, V3) {
        let p = &self.pieces[j];
        let (c, dc, m) = p.eval(f);
        let (g, dg) = self.ramp(self.start[j] + f * p.length);
        let (c, dc) = (c + self.closure * g, dc + self.closure * (dg * p.length));
        let t = dc.normalize();
        let m = (m - t * t.dot(&m)).normalize();
        (c, dc, m)
    }

    /// Arc length of piece j from f = 0 to f = b (composite Gauss–Legendre;
    /// the speed is smooth on a piece, so 8 panels of 4 points are exact to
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

    /// Local parameter f on piece j at arc length `target` from the piece's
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
    for (j, e) in x.windows(2).enumerate() {
        if (e[1] - e[0]).norm() <= 0.0 {
            return Err(ShellError::InvalidInput(format!(
                "centreline edge {j} has zero length"
            )));
        }
    }
    // Each edge's frame (t, m₁, m₂ = t × m₁), m₁ made normal to the edge.
    let mut frames = Vec::with_capacity(n);
    for (j, m) in rod.m1.iter().enumerate() {
        let t = (x[j + 1] - x[j]).normalize();
        let nm = m.norm();
        if nm < 1e-12 {
            return Err(ShellError::InvalidInput(format!("m1 of edge {j} is zero")));
        }
        let m = m / nm;
        let m = m - t * t.dot(&m);
        if m.norm() < 1e-6 {
            return Err(ShellError::InvalidInput(format!(
                "m1 of edge {j} is along the edge"
            )));
        }
        let m = m.normalize();
        frames.push(Matrix3::from_columns(&[t, m, t.cross(&m)]));
    }
    if let Some(l) = opts.rest_length {
        if !(l.is_finite() && l > 0.0) {
            return Err(ShellError::InvalidInput(format!(
                "rest length must be positive, got {l}"
            )));
        }
    }
    let curve = RodCurve::new(x, &frames);
    let pieces = curve.pieces.len();
    let piece_arc: Vec<f64> = (0..pieces).map(|j| curve.arc(j, 1.0)).collect();
    let arc_length: f64 = piece_arc.iter().sum();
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
    // Arc length at the start of every piece (the rod's edge midpoints
    // after the first), and of every rod point k/2 along the rod: a vertex
    // sits in the middle of its piece (where the arc is nearest to it).
    let mut piece_s = Vec::with_capacity(pieces + 1);
    piece_s.push(0.0);
    for &arc in &piece_arc {
        piece_s.push(piece_s.last().copied().unwrap_or(0.0) + arc);
    }
    let mut half_rod_s = Vec::with_capacity(2 * n + 1);
    for j in 0..=n {
        half_rod_s.push(if j == 0 {
            0.0
        } else if j == n {
            arc_length
        } else {
            piece_s[j] + curve.arc(j, 0.5)
        });
        if j < n {
            half_rod_s.push(piece_s[j + 1]);
        }
    }
    let vertex_s: Vec<f64> = half_rod_s.iter().step_by(2).copied().collect();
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
    let mut piece = 0;
    let col_frame: Vec<(V3, V3)> = half_s
        .iter()
        .map(|&sc| {
            while piece + 1 < pieces && piece_s[piece + 1] <= sc {
                piece += 1;
            }
            let local = sc - piece_s[piece];
            let f = if local <= 0.0 {
                0.0
            } else {
                curve.param_at(piece, local, piece_arc[piece])
            };
            let (c, _, m) = curve.eval(piece, f);
            (c, m)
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
            rod_s: half_rod_s.iter().map(|v| v * scale).collect(),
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
