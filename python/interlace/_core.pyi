"""Typed stubs of the Rust extension `interlace._core` (crates/py)."""

from collections.abc import Callable, Sequence
from typing import Any, TypeAlias, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "RodSystem",
    "section_stiffness",
    "near_pairs",
    "near_edge_pairs",
    "pardiso_calls",
    "ShellMesh",
    "ShellSimulation",
    "ShellNotConverged",
]

__version__: str

_F64: TypeAlias = npt.NDArray[np.float64]
_I64: TypeAlias = npt.NDArray[np.int64]
# Array arguments: any real array-like (lists, int or float32 arrays, any memory
# order), read as float64; ids as int64 (crates/py/src/arrays.rs).
_Reals: TypeAlias = npt.ArrayLike
_Ids: TypeAlias = npt.ArrayLike

def section_stiffness(
    young: float,
    poisson: float,
    width: float,
    thickness: float,
    torsion: str = "thin_strip",
    stretch: bool = False,
) -> tuple[float, float, float, float]:
    """(b11 strong axis E t w³/12, b22 weak axis E w t³/12, beta = G J, EA or 0)."""

def pardiso_calls() -> tuple[int, int, int]:
    """(analyses, factorisations, right-hand sides solved) by the Pardiso entry points
    that Ipopt's ``linear_solver pardiso`` loads from this extension (crates/kkt)."""

def near_pairs(
    vertices: _Reals,
    triangles: _Ids,
    triangle_panels: _Ids,
    reach: float,
    vertex_mask: _Reals | None = None,
    triangle_mask: _Reals | None = None,
) -> tuple[_I64, _F64]:
    """(vertex, triangle) pairs of different panels closer than reach (k, 2), sorted, and
    their exact distances (k,)."""

def near_edge_pairs(
    vertices: _Reals, triangles: _Ids, triangle_panels: _Ids, reach: float
) -> tuple[_I64, _F64]:
    """Edge pairs of different panels closer than reach, as their vertices (k, 4)
    (a0, a1, b0, b1), sorted, and their exact segment distances (k,)."""

@final
class RodSystem:
    """Many Discrete Elastic Rods over one variable vector.

    Layout: rods concatenated; rod r's block is [x0, y0, z0, …, xn, yn, zn, θ0 … θ(n−1)].
    Energy and gradient come from one pass, cached on the exact x.
    """

    def __init__(self) -> None: ...
    def add_rod(
        self,
        positions: _Reals,
        theta: _Reals,
        directors: _Reals,
        rest_lengths: _Reals,
        b11: float,
        b22: float,
        beta: float,
        stretch: float = 0.0,
        rest_curvature: _Reals | None = None,
        rest_twist: _Reals | None = None,
        vertex_loads: _Reals | None = None,
        reference_twist: _Reals | None = None,
    ) -> int: ...
    @property
    def n_vars(self) -> int: ...
    @property
    def n_rods(self) -> int: ...
    @property
    def n_constraints(self) -> int: ...
    def n_edges(self, rod: int) -> int: ...
    def rod_offset(self, rod: int) -> int: ...
    def position_index(self, rod: int, vertex: int) -> int: ...
    def theta_index(self, rod: int, edge: int) -> int: ...
    def initial_x(self) -> _F64: ...
    def energy(self, x: _Reals) -> float: ...
    def gradient(self, x: _Reals) -> _F64: ...
    def energy_terms(self, x: _Reals) -> dict[str, float]: ...
    def rod_energy_terms(self, x: _Reals, rod: int) -> dict[str, float]: ...
    def frames(self, x: _Reals, rod: int) -> dict[str, Any]: ...
    def reanchor(self, x: _Reals) -> None: ...
    def max_source_angle(self, x: _Reals) -> float: ...
    def clear_constraints(self) -> None: ...
    def add_clamp(
        self, rod: int, end: str, tangent: list[float], director: list[float], angle: float
    ) -> int: ...
    def clear_clamps(self) -> None: ...
    @property
    def n_clamps(self) -> int: ...
    def clamp_gradient(self, x: _F64) -> _F64: ...
    def add_edge_lengths(self, rod: int, start: int, stop: int) -> tuple[int, int]: ...
    def add_plane(self, rod: int, a: int, b: int, normal: _Reals) -> int: ...
    def add_overlap(
        self,
        kind: str,
        over_rod: int,
        over_vertex: int,
        under_rod: int,
        under_vertex: int,
        offset: float,
    ) -> tuple[int, int]: ...
    def add_overlap_at(
        self,
        kind: str,
        over_rod: int,
        over_edge: int,
        over_s: float,
        under_rod: int,
        under_edge: int,
        under_s: float,
        offset: float,
    ) -> tuple[int, int]: ...
    def constraints(self, x: _Reals) -> _F64: ...
    def jacobian_structure(self) -> tuple[_I64, _I64]: ...
    def jacobian(self, x: _Reals) -> _F64: ...
    def hessian_structure(self) -> tuple[_I64, _I64]: ...
    def hessian_values(self, x: _Reals, obj_factor: float, multipliers: _Reals) -> _F64: ...

class ShellNotConverged(RuntimeError):
    """A shell relaxation reached its step limit (or was stopped) before it was done."""

@final
class ShellMesh:
    """Panel mid-surface meshes (all panels concatenated; rest state = the flat panels)."""

    def __init__(self) -> None: ...
    def add_strip(
        self,
        centreline: _Reals,
        m1: _Reals,
        width: float,
        edge_length: float | None = None,
        rest_length: float | None = None,
        clamp_edges: int = 1,
        min_rows: int = 5,
        anchors: list[int] | tuple[int, ...] = ...,  # default: no anchors
    ) -> int: ...
    def add_mesh(self, vertices: _Reals, triangles: _Ids, rest: _Reals | None = None) -> int: ...
    @property
    def n_panels(self) -> int: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def n_triangles(self) -> int: ...
    @property
    def vertices(self) -> _F64: ...
    @property
    def rest_vertices(self) -> _F64: ...
    @property
    def triangles(self) -> _I64: ...
    @property
    def triangle_panels(self) -> _I64: ...
    @property
    def vertex_panels(self) -> _I64: ...
    @property
    def supports(self) -> _I64: ...
    def panel(self, panel: int) -> dict[str, Any]: ...
    def centreline_vertex(self, panel: int, rod_vertex: int) -> int: ...
    def nearest_vertex(self, point: _Reals, panel: int | None = None) -> int: ...

@final
class ShellSimulation:
    """Newmark relaxation of a ShellMesh with intersection-contour pushes."""

    def __new__(
        cls,
        mesh: ShellMesh,
        materials: list[tuple[float, float, float, float]],
        *,
        dt: float = 1.0,
        stability: float = 1.0,
        corrector_iterations: int = 1,
        corrector_tolerance: float = 1e-3,
        viscous_damping: float = 0.0,
        kinetic_damping: bool = True,
        gravity: _Reals | None = None,
        contact: bool = True,
        self_contact: bool = True,
        h0: float | None = None,
        g0: float = 1.0,
        repulsion: bool = True,
        coupling_stiffness: float | None = None,
        residual_tolerance: float | None = None,
        displacement_tolerance: float | None = None,
        require_rest: bool = True,
        mass_update_interval: int = 200,
        membrane: bool = True,
        bending: bool = True,
        length_coefficient: float = 0.0,
        area_coefficient: float = 0.0,
        bending_coefficient: float | None = None,
        gauss_curvature: bool = True,
    ) -> ShellSimulation: ...
    def fix_vertices(self, vertices: list[int]) -> None: ...
    def fix_supports(self) -> None: ...
    def release_all(self) -> None: ...
    def add_coupling(
        self,
        a: int | Sequence[tuple[int, float]],  # a vertex, or 1–2 (vertex, weight) pairs summing to 1
        b: int | Sequence[tuple[int, float]],
        *,
        vector: _Reals | None = None,
        distance: float | None = None,
        stiffness: float | None = None,
        frame: tuple[int, int, int, int] | None = None,  # over panel's P, Q (along), R, S (across)
    ) -> int: ...
    def step(self) -> dict[str, Any]: ...
    def run(
        self,
        max_steps: int,
        progress_every: int = 0,
        callback: Callable[[dict[str, Any]], Any] | None = None,
    ) -> dict[str, Any]: ...
    def intersections(self) -> list[dict[str, Any]]: ...
    def intersection_count(self) -> int: ...
    def energy(self) -> dict[str, float]: ...
    def residual(self) -> float: ...
    def forces(self) -> _F64: ...
    def potential(self, positions: _Reals | None = None) -> float: ...
    def gradient(self, positions: _Reals | None = None, repulsion: bool = True) -> _F64: ...
    def refresh_contact(self) -> int: ...
    def set_candidate_limit(self, limit: int) -> None: ...
    def time_of_impact(self, start: _Reals, end: _Reals) -> float: ...
    def active_repulsion_pairs(self) -> _I64: ...
    def repulsion_gauss_newton(self) -> tuple[_I64, _F64]: ...
    def pair_distances(self, pairs: _Ids, positions: _Reals | None = None) -> tuple[_F64, _I64, _F64]: ...
    def edge_pair_distances(
        self, pairs: _Ids, positions: _Reals | None = None
    ) -> tuple[_F64, _I64, _F64]: ...
    def set_edge_repulsion(self, pairs: _Ids) -> None: ...
    def set_barrier(
        self,
        thickness: Sequence[float],
        width: float,
        stiffness: float | None = None,
        edge_pairs: _Ids | None = None,
        follow_edges: bool = False,
    ) -> None: ...
    def clear_barrier(self) -> None: ...
    def static_newton(
        self,
        max_iterations: int,
        tolerance: float,
        callback: Callable[[dict[str, Any]], Any] | None = None,
        repulsion_curvature: bool = True,
        contacts_ahead: bool = True,
    ) -> dict[str, Any]: ...
    def edge_contact_pairs(
        self, thickness: Sequence[float], reach: float, interior: bool = False
    ) -> tuple[_I64, _F64]: ...
    def hessian_structure(
        self, pairs: _Ids | None = None, edge_pairs: _Ids | None = None
    ) -> tuple[_I64, _I64]: ...
    def hessian_values(
        self,
        positions: _Reals | None = None,
        lagrange: _Reals | None = None,
        obj_factor: float = 1.0,
        repulsion_curvature: bool = True,
    ) -> tuple[_F64, int]: ...
    def coupling_pairs(self) -> _I64: ...  # per point the vertex of the larger weight
    def coupling_points(self) -> tuple[_I64, _F64]: ...  # ids, weights (k, 2, 2)
    def reactions(self) -> _F64: ...
    def coupling_energy(self) -> float: ...
    def coupling_violations(self) -> _F64: ...
    def centreline(self, panel: int) -> _F64: ...
    def set_positions(self, positions: _Reals) -> None: ...
    def current_mesh(self) -> ShellMesh: ...
    @property
    def positions(self) -> _F64: ...
    @property
    def velocities(self) -> _F64: ...
    @property
    def triangles(self) -> _I64: ...
    @property
    def triangle_panels(self) -> _I64: ...
    @property
    def fixed(self) -> Any: ...
    @property
    def steps(self) -> int: ...
    @property
    def last_report(self) -> dict[str, Any]: ...
    @property
    def n_vertices(self) -> int: ...
    @property
    def n_triangles(self) -> int: ...
    @property
    def physical_masses(self) -> _F64: ...
    @property
    def residual_tolerance(self) -> float: ...
    @property
    def displacement_tolerance(self) -> float: ...
    @property
    def push_limit(self) -> float: ...
    @property
    def mean_edge_length(self) -> float: ...
    @property
    def default_coupling_stiffness(self) -> float: ...
