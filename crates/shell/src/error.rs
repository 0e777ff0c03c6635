//! Errors are values: every fallible entry point returns `Result<_, ShellError>`.

use std::fmt;

/// One remaining intersection, reported when the relaxation gives up.
#[derive(Debug, Clone, PartialEq)]
pub struct IntersectionSite {
    /// Panel of the first triangle.
    pub panel_a: usize,
    /// Panel of the second triangle.
    pub panel_b: usize,
    /// Triangle ids (global).
    pub triangles: [usize; 2],
    /// A point on the intersection (a crossing point), metres.
    pub point: [f64; 3],
}

/// Everything that can go wrong in the shell kernel.
#[derive(Debug, Clone, PartialEq)]
pub enum ShellError {
    /// No vertex or no triangle where some are needed.
    EmptyMesh,
    /// Bad caller input (shapes, ranges, non-positive parameters ...).
    InvalidInput(String),
    /// A vertex index outside the mesh.
    IndexOutOfRange { index: usize, len: usize },
    /// A triangle with (near) zero area in the rest state, or repeated vertices.
    DegenerateTriangle { triangle: usize },
    /// An edge shared by more than two triangles, or two triangles that
    /// traverse their common edge in the same direction (inconsistent orientation).
    NonManifold { edge: [usize; 2] },
    /// NaN or infinity in the input or in the state (the relaxation blew up).
    NonFinite { what: String },
    /// The broad phase found more overlapping triangle boxes than its limit
    /// (the positions have blown up, or panels overlap over large areas).
    TooManyCandidates {
        limit: usize,
        triangles: usize,
        /// Largest extent of a triangle's box at those positions (m).
        largest_triangle_box: f64,
    },
    /// The step limit was reached before the panels were intersection-free and
    /// at rest. The simulation keeps the partial geometry.
    NotConverged {
        steps: usize,
        /// Crossing triangle pairs still present (exhaustive exact check).
        remaining_pairs: usize,
        /// Up to a few of them, with a point each.
        sites: Vec<IntersectionSite>,
        /// Max norm of the net force on free vertices (N).
        residual: f64,
        /// Kinetic energy (pseudo-dynamic, J).
        kinetic_energy: f64,
    },
}

impl fmt::Display for ShellError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShellError::EmptyMesh => write!(f, "empty mesh: no vertices or no triangles"),
            ShellError::InvalidInput(msg) => write!(f, "invalid input: {msg}"),
            ShellError::IndexOutOfRange { index, len } => {
                write!(
                    f,
                    "vertex index {index} out of range (mesh has {len} vertices)"
                )
            }
            ShellError::DegenerateTriangle { triangle } => write!(
                f,
                "triangle {triangle} is degenerate (zero rest area or repeated vertex)"
            ),
            ShellError::NonManifold { edge } => write!(
                f,
                "edge ({}, {}) is non-manifold or inconsistently oriented",
                edge[0], edge[1]
            ),
            ShellError::NonFinite { what } => write!(f, "non-finite value in {what}"),
            ShellError::TooManyCandidates {
                limit,
                triangles,
                largest_triangle_box,
            } => write!(
                f,
                "contact broad phase: more than {limit} candidate triangle pairs for \
                 {triangles} triangles (the largest triangle now spans \
                 {largest_triangle_box:.3e} m): the relaxation has blown up or panels \
                 overlap over large areas; lower the time step (dt), the loads or the \
                 coupling stiffness, or start from positions closer to equilibrium"
            ),
            ShellError::NotConverged {
                steps,
                remaining_pairs,
                sites,
                residual,
                kinetic_energy,
            } => {
                write!(
                    f,
                    "shell relaxation not converged after {steps} steps: \
                     {remaining_pairs} crossing triangle pair(s) remain, \
                     residual {residual:.3e} N, kinetic energy {kinetic_energy:.3e} J"
                )?;
                for s in sites {
                    write!(
                        f,
                        "; panels {}/{} (triangles {}/{}) near ({:.4}, {:.4}, {:.4})",
                        s.panel_a,
                        s.panel_b,
                        s.triangles[0],
                        s.triangles[1],
                        s.point[0],
                        s.point[1],
                        s.point[2]
                    )?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for ShellError {}
