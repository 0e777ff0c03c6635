"""Issue 15's corpus of hostile input, as fast parametrised tests: every bad design is
exit 2 with one line per problem naming the path and a short value, before any solve."""

from __future__ import annotations

import copy
import json
import os
import stat
import threading

import pytest

import interlace
from interlace import cli
from interlace.design import LIMITS, from_dict

# numpy's RuntimeWarnings are not for users: each one is a bug to fix at its source.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def base() -> dict:
    return {
        "name": "pair",
        "panels": [
            {"name": "A", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [0, 0, 0], "end": [6, 0, 0], "edges": 12},
            {"name": "B", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [3, -3, 0], "end": [3, 3, 0], "edges": 12},
        ],
        "overlaps": [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2}],
    }


def mutated(fn) -> dict:
    d = copy.deepcopy(base())
    fn(d)
    return d


def _many_overlaps(d: dict) -> None:
    # 4000 overlaps of one pair, 1 m apart along a line: a quadratic check took 24 s.
    d["handle_tolerance"] = 0.1
    d["overlaps"] = [
        {"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2 + 1e-4 * j} for j in range(4000)
    ]


# (id, mutation, a piece of the expected message)
def _thick(d, t):
    """Every panel t thick (0.1 m wide), the first overlap's offset t."""
    for p in d["panels"]:
        p.update(width=0.1, thickness=t)
    d["overlaps"][0].update(offset=t)


CORPUS = [
    ("width 1e308", lambda d: d["panels"][0].update(width=1e308), "panels[0].width: 1e+308 is not allowed"),
    ("thickness 1e-100", lambda d: d["panels"][0].update(thickness=1e-100), "panels[0].thickness: 1e-100 m is thinner"),
    ("rho 1e308 gravity", lambda d: d.update(gravity=True, material={"rho": 1e308}), "material.rho: 1e+308 is not allowed"),
    ("twist 1e308", lambda d: d["panels"][0].update(twist_deg=[1e308, 0]), "panels[0].twist_deg[0]: 1e+308° is beyond one turn"),
    ("twist 1e7", lambda d: d["panels"][0].update(twist_deg=[1e7, 0]), "panels[0].twist_deg[0]: 10000000.0° is beyond one turn"),
    ("twist 720", lambda d: d["panels"][1].update(twist_deg=[0, 720]), "panels[1].twist_deg[1]: 720.0° is beyond one turn"),
    ("length 1e308", lambda d: d["panels"][0].update(length=1e308), "panels[0].length: 1e+308 is not allowed"),
    ("length 1e-9", lambda d: d["panels"][0].update(length=1e-9), "panels[0].length: 1e-09 m is shorter"),
    ("E 1e300", lambda d: d.update(material={"E": 1e300}), "material.E: 1e+300 Pa is stiffer than any material"),
    ("coordinate 1e12", lambda d: d["panels"][0].update(start=[1e12, 0, 0]), "panels[0].start[0]: 1000000000000.0 is not allowed"),
    ("name too long", lambda d: d["panels"][0].update(name="x" * 300), "panels[0].name: 'xxxxxxxxxxxxxxxxxxxxxxxxxx"),
    ("name empty", lambda d: d["panels"][0].update(name=""), "panels[0].name"),
    ("name control", lambda d: d["panels"][0].update(name="a\x07b"), "panels[0].name: 'a\\x07b' holds control characters"),
    ("design name 50 MB", lambda d: d.update(name="n" * 50_000_000), "name: 'nnnnnnnnnnnnnnnnnnnnnnnnnn"),
    ("panels 600", lambda d: d.update(panels=d["panels"] * 300), "panels: 600 items: at most 500 are allowed"),
    ("edges total", lambda d: d.update(panels=[dict(d["panels"][0], name=f"P{k}", edges=2000) for k in range(30)], overlaps=[]), "panels: 60000 rod edges in all"),
    ("misspelt key", lambda d: d["panels"][0].update(lenght=8.0), "unknown field 'lenght' (did you mean 'length'?)"),
    ("misspelt top key", lambda d: d.update(overlap=[]), "unknown field 'overlap' (did you mean 'overlaps'?)"),
    ("misspelt panel", lambda d: d["overlaps"][0].update(under="b"), "overlaps[0].under: 'b' is not a panel name (did you mean 'B'?)"),
    ("misspelt kind", lambda d: d["overlaps"][0].update(kind="stacke"), "(did you mean 'stacked'?)"),
    ("offset beyond length", lambda d: d["overlaps"][0].update(offset=100.0), "overlaps[0].offset: 100.0 is not allowed"),
    ("4000 overlaps one pair", _many_overlaps, "overlaps[1]: duplicates overlaps[0]"),
    # faces that would meet at the connector (a 50 mm square section at a 50 mm offset)
    ("offset within the thicknesses", lambda d: _thick(d, 0.06),
     "overlaps[0].offset: 0.06 m is not more than the half-thicknesses of 'A' and 'B', (t_over + t_under)/2 = 0.06 m"),
]


@pytest.mark.parametrize("mutate,message", [c[1:] for c in CORPUS], ids=[c[0] for c in CORPUS])
def test_corpus_is_a_design_error_naming_path_and_value(mutate, message):
    with pytest.raises(interlace.DesignError) as err:
        from_dict(mutated(mutate))
    text = str(err.value)
    assert message in text
    for line in text.splitlines():
        assert len(line) < 400  # never echoes a huge value


def test_all_errors_at_once_each_on_its_own_line():
    def three(d):
        d["panels"][0]["width"] = -1
        d["panels"][1]["lenght"] = 3
        d["overlaps"][0]["kind"] = "glued"

    with pytest.raises(interlace.DesignError) as err:
        from_dict(mutated(three))
    lines = str(err.value).splitlines()
    assert len(lines) == 3, lines
    assert [p for p, _ in err.value.errors] == ["panels[0].width", "panels[1]", "overlaps[0].kind"]


def test_all_physical_errors_at_once():
    def two(d):
        d["panels"][0]["end"] = [9, 0, 0]  # span > length
        d["panels"][1]["twist_deg"] = [0, 400]

    with pytest.raises(interlace.DesignError) as err:
        from_dict(mutated(two))
    assert [p for p, _ in err.value.errors] == ["panels[0].end", "panels[1].twist_deg[1]"]


def test_a_design_built_in_code_is_validated_on_construction():
    d = from_dict(base())
    p = d.panels[0]
    with pytest.raises(interlace.DesignError, match=r"panels\[0\]\.end: span .* must be shorter than length"):
        interlace.Design(panels=(interlace.Panel("A", 5.0, 0.24, 0.015, p.start, p.end), d.panels[1]))
    with pytest.raises(interlace.DesignError, match="not a number"):
        interlace.Panel("A", "8", 0.24, 0.015, (0, 0, 0), (6, 0, 0))  # the panel alone is data...
        interlace.Design(panels=(interlace.Panel("A", "8", 0.24, 0.015, (0, 0, 0), (6, 0, 0)),))


def test_with_helpers_validate_and_suggest():
    d = from_dict(base())
    d2 = d.with_panel("A", twist_deg=(30, -30))
    assert d2.panels[0].twist_deg == (30.0, -30.0) and d.panels[0].twist_deg == (0.0, 0.0)
    assert d.with_overlap(("A", "B"), offset=0.3).overlaps[0].offset == 0.3
    assert d.with_overlap(0, kind="vertical").overlaps[0].kind == "vertical"
    assert d.with_panel("B", material={"E": 1.1e10}).panels[1].material.E == 1.1e10
    assert d.with_material(E=9e9).panels[0].material.E == 9e9
    with pytest.raises(interlace.DesignError, match=r"'a' is not a panel name \(did you mean 'A'\?\)"):
        d.with_panel("a", length=9)
    with pytest.raises(interlace.DesignError, match=r"unknown field 'twist' \(did you mean 'twist_deg'\?\)"):
        d.with_panel("A", twist=(1, 2))
    with pytest.raises(interlace.DesignError, match=r"twist_deg\[0\]: 9000.0° is beyond one turn"):
        d.with_panel("A", twist_deg=(9000, 0))


def test_solve_checks_stage_names():
    d = from_dict(base())
    for stages, message in (
        (("IV",), "'IV' is not a stage"),
        (("I", "III"), "stages run in order"),
        ((), "no stage given"),
        (("II",), "stages run in order"),
        ("I", None),
    ):
        if message is None:
            continue
        with pytest.raises(interlace.DesignError, match=message.replace("(", r"\(").replace(")", r"\)").replace("?", r"\?")):
            interlace.solve(d, stages=stages)


@pytest.mark.parametrize(
    "text,message",
    [
        ('{"panels": [' + "1" * 5000 + "]}", "a number of 5000 characters"),
        ('{"panels": [1' + "0" * 400 + ".0]}", "a number of 403 characters"),
        ('{"panels": [1e400]}', "not allowed: numbers must be finite"),
        ('{"panels": [NaN]}', "NaN is not allowed"),
        ("[" * 990 + "]" * 990, "nested too deeply"),
        ("[" * 100000 + "]" * 100000, "nested too deeply"),
        (json.dumps(base())[:-1] + ', "description": "x", "name": "\\ud800"}', "lone surrogate"),
    ],
    ids=["5000 digits", "400 zeros", "1e400", "NaN", "990 deep", "100000 deep", "lone surrogate"],
)
def test_hostile_files_are_exit_2(tmp_path, capsys, text, message):
    path = tmp_path / "d.json"
    path.write_text(text)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_dev_zero_and_a_fifo_are_refused_without_reading(tmp_path, capsys):
    assert cli.main(["validate", "/dev/zero"]) == 2
    assert "not a regular file" in capsys.readouterr().err
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    done = []
    t = threading.Thread(target=lambda: done.append(cli.main(["validate", str(fifo)])), daemon=True)
    t.start()
    t.join(30)
    assert done == [2]  # did not block on the FIFO
    assert "not a regular file" in capsys.readouterr().err


def test_a_file_over_the_size_limit_is_refused(tmp_path, capsys):
    path = tmp_path / "big.json"
    with open(path, "wb") as f:
        f.truncate(LIMITS["file_bytes"] + 1)  # sparse: no disk used
    assert cli.main(["validate", str(path)]) == 2
    assert f"may have at most {LIMITS['file_bytes']} bytes" in capsys.readouterr().err


def test_messages_never_echo_huge_values(tmp_path, capsys):
    path = tmp_path / "d.json"
    path.write_text(json.dumps(mutated(lambda d: d["panels"][0].update(name="y" * 5_000_000))))
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err) < 1000 and "too long" in err


def test_names_as_file_and_plot_text():
    from interlace.names import plot_text, safe_stem

    assert plot_text("a$b\\c") == "a\\$b\\\\c"
    assert safe_stem("../../etc/passwd") == "_.._etc_passwd"
    assert safe_stem("x" * 1000) == "x" * 100
    assert safe_stem("ünïcode/ ok") == "n_code__ok" or safe_stem("ünïcode/ ok").isascii()


def test_unwritable_parent_is_exit_2(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    d = tmp_path / "d.json"
    d.write_text(json.dumps(base()))
    assert cli.main(["run", str(d), "--out", str(ro / "x"), "--quiet"]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_the_cli_hides_no_runtime_warning(tmp_path, monkeypatch):
    """No global filter swallows numpy's warnings (one did, hiding their sources): a
    RuntimeWarning raised inside a command reaches the warnings machinery, where this
    module's filter makes it an error and the CLI's last line of defence an exit 1."""
    import numpy as np

    def warns(args):
        np.float64(1.0) / np.float64(0.0)  # divide by zero: a RuntimeWarning
        return 0

    monkeypatch.setattr(cli, "_cmd_validate", warns)
    path = tmp_path / "d.json"
    path.write_text(json.dumps(base()))
    assert cli.main(["validate", str(path)]) == 1
