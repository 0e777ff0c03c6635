"""Issue 15: every array argument of `interlace._core` takes any real array-like.

float32, integer, Fortran-ordered, strided arrays and lists give exactly the answer
of the same values as a C-ordered float64 array (a binding reading strides or
dtypes wrongly gives another answer); a wrong shape, a non-real dtype or a NaN
where it matters is one ValueError/TypeError naming the argument. Once a float32
array was "'ndarray' object is not an instance of 'ndarray'"."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from interlace import _core

# numpy's RuntimeWarnings are not for users: each one is a bug to fix at its source.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

# One straight rod of 6 edges along x, integer-valued so that an integer array of the
# same values is the same argument.
N = 6
POS = np.column_stack([np.arange(N + 1), np.zeros(N + 1), np.zeros(N + 1)]).astype(float)
THETA = np.zeros(N)
D1 = np.tile([0.0, 1.0, 0.0], (N, 1))
REST = np.ones(N)


def rod(**arrays: Any) -> _core.RodSystem:
    s = _core.RodSystem()
    a = {"positions": POS, "theta": THETA, "directors": D1, "rest_lengths": REST, **arrays}
    s.add_rod(a.pop("positions"), a.pop("theta"), a.pop("directors"), a.pop("rest_lengths"), 2.0, 1.0, 0.5, **a)
    s.add_edge_lengths(0, 0, N)
    return s


def x_of(s: _core.RodSystem) -> np.ndarray:
    x = s.initial_x().copy()
    x[s.theta_index(0, 2)] = 1.0  # a twist, so that the energy and gradient are not zero
    return x


# Two unit squares, 1 m apart in z (panel-local triangles).
SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
TRIS = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


def mesh(vertices: Any = SQUARE, triangles: Any = TRIS, rest: Any = None) -> _core.ShellMesh:
    m = _core.ShellMesh()
    m.add_mesh(vertices, triangles, rest)
    m.add_mesh(SQUARE + [0, 0, 1], TRIS)
    return m


def sim(**kw: Any) -> _core.ShellSimulation:
    return _core.ShellSimulation(mesh(), [(1e9, 0.3, 0.01, 500.0)], **kw)


X8 = np.vstack([SQUARE, SQUARE + [0, 0, 1]])  # the simulation's positions
PAIRS = np.array([[4, 0], [6, 1]], dtype=np.int64)  # (vertex of panel 1, triangle of panel 0)


def hessian(positions: Any = None, lagrange: Any = None) -> Any:
    s = sim()
    s.hessian_structure(PAIRS)
    return s.hessian_values(positions, lagrange)


# name -> (call taking the argument, a good float64 value)
REALS: dict[str, tuple[Callable[[Any], Any], np.ndarray]] = {
    "add_rod positions": (lambda a: rod(positions=a).initial_x(), POS),
    "add_rod theta": (lambda a: rod(theta=a).initial_x(), THETA + 1),
    "add_rod directors": (lambda a: rod(directors=a).initial_x(), D1),
    "add_rod rest_lengths": (lambda a: rod(rest_lengths=a).energy_terms(rod().initial_x()), REST + 1),
    "add_rod rest_curvature": (lambda a: rod(rest_curvature=a).energy(rod().initial_x()), np.ones((N - 1, 4))),
    "add_rod rest_twist": (lambda a: rod(rest_twist=a).energy(rod().initial_x()), np.ones(N - 1)),
    "add_rod vertex_loads": (lambda a: rod(vertex_loads=a).gradient(rod().initial_x()), np.ones((N + 1, 3))),
    "add_rod reference_twist": (lambda a: rod(reference_twist=a).energy(rod().initial_x()), np.ones(N - 1)),
    "energy x": (lambda a: rod().energy(a), x_of(rod())),
    "gradient x": (lambda a: rod().gradient(a), x_of(rod())),
    "energy_terms x": (lambda a: rod().energy_terms(a), x_of(rod())),
    "rod_energy_terms x": (lambda a: rod().rod_energy_terms(a, 0), x_of(rod())),
    "frames x": (lambda a: rod().frames(a, 0), x_of(rod())),
    "reanchor x": (lambda a: rod().reanchor(a), x_of(rod())),
    "max_source_angle x": (lambda a: rod().max_source_angle(a), x_of(rod())),
    "constraints x": (lambda a: rod().constraints(a), x_of(rod())),
    "jacobian x": (lambda a: rod().jacobian(a), x_of(rod())),
    "hessian_values x": (lambda a: rod().hessian_values(a, 1.0, np.ones(N)), x_of(rod())),
    "hessian_values multipliers": (lambda a: rod().hessian_values(x_of(rod()), 1.0, a), np.arange(N) + 1.0),
    "add_plane normal": (lambda a: rod().add_plane(0, 0, 1, a), np.array([0.0, 0.0, 1.0])),
    "add_strip centreline": (lambda a: _strip(a, D1), POS),
    "add_strip m1": (lambda a: _strip(POS, a), D1),
    "add_mesh vertices": (lambda a: mesh(vertices=a).vertices, SQUARE),
    "add_mesh rest": (lambda a: mesh(rest=a).rest_vertices, SQUARE),
    "nearest_vertex point": (lambda a: mesh().nearest_vertex(a), np.array([1.0, 1.0, 1.0])),
    "ShellSimulation gravity": (lambda a: sim(gravity=a).potential(), np.array([0.0, 0.0, -10.0])),
    "add_coupling vector": (lambda a: _coupled(a), np.array([0.0, 0.0, -1.0])),
    "potential positions": (lambda a: sim().potential(a), X8 + [0, 0, 1]),
    "gradient positions": (lambda a: sim().gradient(a), X8 * 2),
    "time_of_impact start": (lambda a: sim().time_of_impact(a, X8), X8 * 2),
    "time_of_impact end": (lambda a: sim().time_of_impact(X8, a), X8 * [1, 1, -1]),
    "pair_distances positions": (lambda a: sim().pair_distances(PAIRS, a), X8 * 2),
    "hessian_values positions": (lambda a: hessian(positions=a), X8 * 2),
    "hessian_values lagrange": (lambda a: hessian(lagrange=a), np.array([1.0, 2.0])),
    "set_positions positions": (lambda a: _set(a), X8 * 2),
}


def _strip(centreline: Any, m1: Any) -> Any:
    m = _core.ShellMesh()
    m.add_strip(centreline, m1, 1.0)
    return m.vertices


def _coupled(vector: Any) -> Any:
    s = sim()
    s.add_coupling(0, 4, vector=vector, stiffness=10.0)
    return s.potential()


def _set(positions: Any) -> Any:
    s = sim()
    s.set_positions(positions)
    return s.positions


IDS: dict[str, tuple[Callable[[Any], Any], np.ndarray]] = {
    "add_mesh triangles": (lambda a: mesh(triangles=a).triangles, TRIS),
    "pair_distances pairs": (lambda a: sim().pair_distances(a), PAIRS),
    "hessian_structure pairs": (lambda a: sim().hessian_structure(a), PAIRS),
}


def outcome(f: Callable[[], Any]) -> Any:
    try:
        return ("ok", f())
    except Exception as e:  # compared below: the same error for the same values
        return ("error", type(e).__name__, str(e))


def same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return isinstance(b, tuple | list) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, np.ndarray | float | int):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    return bool(a == b)


def strided(a: np.ndarray) -> np.ndarray:
    """The values of ``a`` as a view with a step of 2 along its first axis."""
    wide = np.repeat(a, 2, axis=0)
    return wide[::2]


FLOAT_VARIANTS: dict[str, Callable[[np.ndarray], Any]] = {
    "float32": lambda a: a.astype(np.float32),
    "int64": lambda a: np.round(a).astype(np.int64),
    "bool": lambda a: a != 0,
    "fortran": np.asfortranarray,
    "strided": strided,
    "reversed view": lambda a: a[::-1].copy()[::-1],
    "list": lambda a: a.tolist(),
}


@pytest.mark.parametrize("variant", FLOAT_VARIANTS)
@pytest.mark.parametrize("case", REALS)
def test_any_real_array_like_is_read_as_float64(case: str, variant: str) -> None:
    call, good = REALS[case]
    value = FLOAT_VARIANTS[variant](good)
    reference = np.ascontiguousarray(np.asarray(value, dtype=np.float64))
    got, want = outcome(lambda: call(value)), outcome(lambda: call(reference))
    assert same(got, want), (got, want)
    assert "is not an instance of" not in str(got)
    if variant in ("float32", "fortran", "strided", "list"):  # the good values themselves
        assert got[0] == "ok", got


@pytest.mark.parametrize("case", REALS)
def test_a_wrong_shape_is_a_value_error_naming_the_argument(case: str) -> None:
    call, good = REALS[case]
    name = case.split()[-1]
    wrong = good[..., None] if good.ndim == 2 else good.reshape(1, -1)
    with pytest.raises(ValueError, match=rf"^{name}: expected a float64 array of shape .*, got shape "):
        call(wrong)


@pytest.mark.parametrize("bad", ["complex", "str", "object", "ragged"])
@pytest.mark.parametrize("case", ["add_rod positions", "energy x", "add_mesh vertices", "potential positions"])
def test_values_that_are_not_real_numbers_name_the_argument(case: str, bad: str) -> None:
    call, good = REALS[case]
    name = case.split()[-1]
    value = {
        "complex": good.astype(complex),
        "str": "1, 2, 3",
        "object": np.array([object()] * len(good)),
        "ragged": [[1.0, 2.0], [3.0]],
    }[bad]
    with pytest.raises((TypeError, ValueError), match=rf"^{name}: expected a float64 array"):
        call(value)


NAN_MATTERS = [
    ("add_rod positions", "`positions` entry 6 is not finite"),
    ("add_rod rest_lengths", "`rest_lengths` entry 5 is not finite"),
    ("energy x", "theta of edge 5 is not finite"),
    ("hessian_values multipliers", "multipliers must be finite"),
    ("add_plane normal", "normal .* not finite"),
    ("add_mesh vertices", "non-finite value in mesh positions"),
    ("potential positions", "positions: non-finite value"),
    ("hessian_values lagrange", "lagrange: expected 2 finite multipliers"),
    ("set_positions positions", "non-finite value in positions"),
]


@pytest.mark.parametrize("case,message", NAN_MATTERS, ids=[c for c, _ in NAN_MATTERS])
def test_nan_is_a_value_error(case: str, message: str) -> None:
    call, good = REALS[case]
    bad = good.astype(float).copy()
    bad.flat[-1] = np.nan
    with pytest.raises(ValueError, match=message):
        call(bad)


@pytest.mark.parametrize("case", IDS)
def test_ids_take_any_integer_array_like(case: str) -> None:
    call, good = IDS[case]
    want = outcome(lambda: call(good))
    assert want[0] == "ok", want
    for value in (good.astype(np.int32), good.astype(np.uint16), np.asfortranarray(good), strided(good), good.tolist()):
        assert same(outcome(lambda v=value: call(v)), want)


@pytest.mark.parametrize("case", IDS)
def test_ids_refuse_floats_negative_ids_and_wrong_shapes(case: str) -> None:
    call, good = IDS[case]
    name = case.split()[-1]
    with pytest.raises(TypeError, match=rf"^{name}: expected an int64 array of shape \(k, \d\), got dtype float64"):
        call(good.astype(float))
    with pytest.raises(ValueError, match=rf"^{name}: expected an int64 array of shape \(k, \d\), got shape"):
        call(good[:, :1])
    negative = good.copy()
    negative[0, 0] = -1
    with pytest.raises(ValueError, match=rf"^{name}: negative id -1"):
        call(negative)


def test_empty_pairs_are_no_pairs() -> None:
    s = sim()
    assert s.pair_distances([])[0].shape == (0,)
    assert len(s.hessian_structure([])[0]) == len(sim().hessian_structure()[0])
