//! Errors of the rod kernel. Every failure is a value; nothing here panics.

use std::fmt;

/// What went wrong, with enough context (rod, vertex/edge, value) to act on.
#[derive(Debug, Clone, PartialEq)]
pub enum RodError {
    /// A rod needs at least 3 edges (4 vertices).
    TooFewEdges { rod: usize, edges: usize },
    /// An array of the spec has the wrong length.
    LengthMismatch {
        rod: usize,
        field: &'static str,
        expected: usize,
        got: usize,
    },
    /// A spec entry is NaN or infinite.
    NonFiniteInput {
        rod: usize,
        field: &'static str,
        index: usize,
        value: f64,
    },
    /// A variable of `x` is NaN or infinite.
    NonFiniteVariable {
        rod: usize,
        what: &'static str,
        index: usize,
        value: f64,
    },
    /// `x` (or an output buffer) has the wrong length.
    WrongVectorLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// An edge has (nearly) zero length.
    ZeroLengthEdge {
        rod: usize,
        edge: usize,
        length: f64,
    },
    /// A rest length is not strictly positive.
    NonPositiveRestLength { rod: usize, edge: usize, value: f64 },
    /// A reference director is (nearly) parallel to its edge.
    DirectorParallelToTangent { rod: usize, edge: usize },
    /// A tangent has turned (nearly) 180° from its source: the parallel
    /// transport is singular there.
    TangentReversed {
        rod: usize,
        edge: usize,
        angle_deg: f64,
    },
    /// Two consecutive edges point (nearly) opposite ways: infinite curvature.
    FoldedBack { rod: usize, vertex: usize },
    /// A stiffness or material quantity is invalid.
    InvalidMaterial {
        quantity: &'static str,
        value: f64,
        requirement: &'static str,
    },
    /// A rod's stiffness entry is negative or not finite.
    InvalidStiffness {
        rod: usize,
        field: &'static str,
        value: f64,
    },
    /// A rod index is out of range.
    RodOutOfRange { rod: usize, n_rods: usize },
    /// A vertex index is out of range.
    VertexOutOfRange {
        rod: usize,
        vertex: usize,
        n_vertices: usize,
    },
    /// An edge range is out of range or reversed.
    EdgeRangeInvalid {
        rod: usize,
        start: usize,
        end: usize,
        n_edges: usize,
    },
    /// A constraint cannot be posed as asked.
    InvalidConstraint { message: String },
    /// A clamp cannot be posed as asked.
    InvalidClamp { rod: usize, message: String },
}

impl fmt::Display for RodError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use RodError::*;
        match self {
            TooFewEdges { rod, edges } => write!(
                f,
                "rod {rod}: a rod needs at least 3 edges (4 vertices), got {edges} edges"
            ),
            LengthMismatch {
                rod,
                field,
                expected,
                got,
            } => write!(
                f,
                "rod {rod}: `{field}` has {got} entries, expected {expected}"
            ),
            NonFiniteInput {
                rod,
                field,
                index,
                value,
            } => write!(
                f,
                "rod {rod}: `{field}` entry {index} is not finite ({value})"
            ),
            NonFiniteVariable {
                rod,
                what,
                index,
                value,
            } => write!(
                f,
                "rod {rod}: {what} {index} is not finite ({value}) in the variable vector"
            ),
            WrongVectorLength {
                what,
                expected,
                got,
            } => write!(f, "{what} has length {got}, expected {expected}"),
            ZeroLengthEdge { rod, edge, length } => write!(
                f,
                "rod {rod}: edge {edge} has zero length ({length:e} m); its tangent is undefined"
            ),
            NonPositiveRestLength { rod, edge, value } => write!(
                f,
                "rod {rod}: rest length of edge {edge} must be > 0, got {value}"
            ),
            DirectorParallelToTangent { rod, edge } => write!(
                f,
                "rod {rod}: reference director of edge {edge} is (nearly) parallel to the edge \
                 tangent; give a director perpendicular to the edge"
            ),
            TangentReversed {
                rod,
                edge,
                angle_deg,
            } => write!(
                f,
                "rod {rod}: tangent of edge {edge} has turned {angle_deg:.3}° from its source \
                 frame, where parallel transport is singular; re-anchor the frames \
                 (System::reanchor) between solves or split the solve into a continuation"
            ),
            FoldedBack { rod, vertex } => write!(
                f,
                "rod {rod}: the edges at vertex {vertex} fold back onto each other (turning \
                 angle ~180°); the curvature is infinite"
            ),
            InvalidMaterial {
                quantity,
                value,
                requirement,
            } => write!(f, "{quantity} = {value} is invalid: {requirement}"),
            InvalidStiffness { rod, field, value } => write!(
                f,
                "rod {rod}: stiffness `{field}` = {value} is invalid: must be finite and >= 0"
            ),
            RodOutOfRange { rod, n_rods } => {
                write!(
                    f,
                    "rod index {rod} out of range: the system has {n_rods} rods"
                )
            }
            VertexOutOfRange {
                rod,
                vertex,
                n_vertices,
            } => write!(
                f,
                "rod {rod}: vertex {vertex} out of range (the rod has {n_vertices} vertices)"
            ),
            EdgeRangeInvalid {
                rod,
                start,
                end,
                n_edges,
            } => write!(
                f,
                "rod {rod}: edge range {start}..{end} is invalid (the rod has {n_edges} edges)"
            ),
            InvalidConstraint { message } => write!(f, "invalid constraint: {message}"),
            InvalidClamp { rod, message } => write!(f, "rod {rod}: invalid clamp: {message}"),
        }
    }
}

impl std::error::Error for RodError {}
