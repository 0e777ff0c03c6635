"""The Rust handle from Python: numpy in/out, caching, and errors as ValueError."""

from __future__ import annotations

import numpy as np
import pytest

from interlace import _core


def straight(n=6):
    pos = np.zeros((n + 1, 3))
    pos[:, 0] = np.linspace(0, 1, n + 1)
    return pos, np.zeros(n), np.tile([0.0, 1.0, 0.0], (n, 1)), np.full(n, 1.0 / n)


def system(n=6, twist=0.0):
    s = _core.RodSystem()
    pos, th, d1, rest = straight(n)
    th = np.linspace(0, twist, n)
    s.add_rod(pos, th, d1, rest, 2.0, 1.0, 0.5)
    return s


def test_layout_and_energy_of_a_uniform_twist():
    s = system(6, twist=1.0)
    assert s.n_vars == 4 * 6 + 3
    assert s.theta_index(0, 0) == 21 and s.position_index(0, 2) == 6
    x = s.initial_x()
    # E_twist = β Σ m²/l̄ with m = 1/5 per interior vertex and l̄ = 2/6
    assert s.energy_terms(x)["twist"] == pytest.approx(0.5 * 5 * 0.2**2 / (2 / 6))
    assert s.energy(x) == pytest.approx(s.energy_terms(x)["total"])


def test_cache_is_keyed_on_the_values_not_the_array():
    s = system(6, twist=1.0)
    x = s.initial_x()
    e0, g0 = s.energy(x), s.gradient(x)
    x[s.theta_index(0, 5)] += 0.5  # same array object, new values
    assert s.energy(x) != e0
    assert not np.allclose(s.gradient(x), g0)


def test_gradient_matches_finite_differences_through_the_handle():
    s = system(8, twist=2.0)
    x = s.initial_x() + 0.05 * np.random.default_rng(3).standard_normal(s.n_vars)
    g = s.gradient(x)
    h = 1e-6
    fd = np.array([(s.energy(x + h * e) - s.energy(x - h * e)) / (2 * h) for e in np.eye(s.n_vars)])
    assert np.max(np.abs(fd - g)) < 1e-6 * np.max(np.abs(g))


def test_constraints_and_jacobian_shapes():
    s = system(6)
    assert s.add_edge_lengths(0, 0, 6) == (0, 6)
    assert s.add_plane(0, 0, 1, [0.0, 0.0, 1.0]) == 6
    rows, cols = s.jacobian_structure()
    x = s.initial_x()
    assert len(s.jacobian(x)) == len(rows) == len(cols)
    assert np.allclose(s.constraints(x), 0, atol=1e-14)


@pytest.mark.parametrize(
    "mutate,message",
    [
        (
            lambda a: a.update(
                positions=a["positions"][:3],
                theta=np.zeros(2),
                directors=np.tile([0, 1.0, 0], (2, 1)),
                rest_lengths=np.ones(2),
            ),
            "3",
        ),
        (lambda a: a["positions"].__setitem__((2, 1), np.nan), "NaN"),
        (lambda a: a.update(theta=np.zeros(4)), "theta"),
        (lambda a: a.update(positions=np.zeros((7, 2))), "(k, 3)"),
        (lambda a: a.update(directors=np.tile([1.0, 0, 0], (6, 1))), "parallel"),
        (lambda a: a["rest_lengths"].__setitem__(0, 0.0), "rest"),
    ],
    ids=[
        "too few edges",
        "nan",
        "theta length",
        "positions shape",
        "director along tangent",
        "zero rest length",
    ],
)
def test_bad_rods_raise_value_error_with_a_message(mutate, message):
    pos, th, d1, rest = straight()
    a = {"positions": pos, "theta": th, "directors": d1, "rest_lengths": rest}
    mutate(a)
    with pytest.raises(ValueError, match=None) as err:
        _core.RodSystem().add_rod(
            a["positions"], a["theta"], a["directors"], a["rest_lengths"], 2.0, 1.0, 0.5
        )
    assert message.lower() in str(err.value).lower()


def test_bad_calls_raise_not_crash():
    s = system()
    with pytest.raises(ValueError, match="x has 3 entries, the system has 27 variables"):
        s.energy(np.zeros(3))
    with pytest.raises(IndexError, match="rod index 4 out of range"):
        s.frames(s.initial_x(), 4)
    with pytest.raises(ValueError, match='overlap kind "glued"'):
        s.add_overlap("glued", 0, 1, 0, 3, 0.1)
    with pytest.raises(ValueError):
        s.add_overlap("stacked", 0, 1, 0, 3, -0.1)
    x = s.initial_x()
    x[3:6] = x[0:3]  # a zero-length edge
    with pytest.raises(ValueError, match="(?i)zero|length"):
        s.gradient(x)
    x = s.initial_x()
    x[s.position_index(0, 3)] = -5.0  # turn edges back against their sources
    with pytest.raises(ValueError, match="(?i)re-anchor|revers|fold"):
        s.energy(x)


def test_section_stiffness_and_its_errors():
    b11, b22, beta, ea = _core.section_stiffness(8e9, 0.3, 0.24, 0.015)
    assert b22 == pytest.approx(8e9 * 0.24 * 0.015**3 / 12)
    assert b11 == pytest.approx(8e9 * 0.015 * 0.24**3 / 12)
    assert beta == pytest.approx(8e9 / 2.6 * 0.24 * 0.015**3 / 3)
    assert ea == 0.0
    sv = _core.section_stiffness(8e9, 0.3, 0.24, 0.015, "saint_venant")[2]
    assert sv == pytest.approx(beta * (1 - 0.630 * 0.015 / 0.24))
    with pytest.raises(ValueError, match="torsion model"):
        _core.section_stiffness(8e9, 0.3, 0.24, 0.015, "exact")
    with pytest.raises(ValueError, match="(?i)poisson|nu"):
        _core.section_stiffness(8e9, 0.7, 0.24, 0.015)
