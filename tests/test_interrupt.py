"""Issue 15: Ctrl-C within a second. The stop is polled in every IPOPT callback, not
only between iterations: once it is due, no callback calls the kernel again and
IPOPT stops at its next iteration with the current iterate (exit 130 from the CLI,
the last iterate saved)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import big_design

import interlace
from interlace import stages
from interlace.design import from_dict

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def pair(edges: int = 12) -> dict[str, Any]:
    return {
        "name": "pair",
        "panels": [
            {"name": "A", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [0, 0, 0], "end": [6, 0, 0],
             "edges": edges, "twist_deg": [20, -10]},
            {"name": "B", "length": 8.0, "width": 0.24, "thickness": 0.015, "start": [3, -3, 0], "end": [3, 3, 0],
             "edges": edges, "twist_deg": [-20, -10]},
        ],
        "overlaps": [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2}],
    }


@pytest.mark.parametrize("callback", ["objective", "gradient", "constraints", "jacobian", "hessian"])
def test_a_sigint_inside_a_callback_stops_before_the_kernel_runs_again(monkeypatch, callback):
    calls: list[str] = []
    sent: list[int] = []

    def counted(name):
        original = getattr(stages._Problem, name)

        def call(self, *args):
            calls.append(name)
            out = original(self, *args)
            if name == callback and not sent and calls.count(name) == 3:
                sent.append(len(calls))
                os.kill(os.getpid(), signal.SIGINT)  # handled on the next bytecode: sets the flag
            return out

        return call

    for name in ("objective", "gradient", "constraints", "jacobian", "hessian"):
        monkeypatch.setattr(stages._Problem, name, counted(name))
    design = from_dict(pair())
    with pytest.raises(interlace.Interrupted) as err:
        interlace.solve(design, stages=("I", "II", "III"), shell="never")
    assert sent, "the solve ended before the signal"
    # Every callback after the one that saw the signal answered from its last value.
    assert len(calls) == sent[0], calls[sent[0]:]
    assert "interrupted (SIGINT)" in str(err.value)
    last = err.value.last_iterate
    assert last is not None and all(np.all(np.isfinite(p.vertices)) for p in last.panels)




@pytest.mark.parametrize("delay", [0.05, 0.3])
def test_sigint_mid_iteration_exits_130_with_the_last_iterate(tmp_path, delay):
    out = tmp_path / "o"
    p = subprocess.Popen(
        [sys.executable, "-m", "interlace", "run", str(big_design(tmp_path)), "--stages", "I,II", "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stderr is not None
    for line in p.stderr:
        if line.startswith("stage I     it"):
            break
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    sent = time.monotonic()
    err = p.communicate(timeout=300)[1]
    assert p.returncode == 130, err
    assert time.monotonic() - sent < 30  # a generous bound: it once ran on for minutes
    assert "interrupted (SIGINT)" in err and "Traceback" not in err
    names = [n for n in os.listdir(out) if n != ".interlace-output"]
    assert len(names) == 1 and names[0].startswith("last_iterate_stage_"), names
    doc = json.loads((out / names[0]).read_text())
    assert len(doc["last_iterate"]["panels"]) == 22


def test_a_watch_leaves_an_ignored_sigint_ignored():
    """A process started with SIGINT ignored (a background job, nohup) keeps ignoring it
    during a solve, and a watch elsewhere still installs its own handler."""
    from interlace.interrupt import Watch

    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with Watch() as w:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert w.stop_reason() is None
        signal.signal(signal.SIGINT, signal.default_int_handler)
        with Watch():
            assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)
