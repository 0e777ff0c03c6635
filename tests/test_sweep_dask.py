"""Sweeps on Dask: a LocalCluster, a scheduler and worker started here, a killed sweep
resumed, failing variants in the table."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import interlace
from interlace.sweep import store

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "sweeps" / "trefoil.json"


def _compare(df: pd.DataFrame) -> pd.DataFrame:
    """The table without how and where each variant ran."""
    return df.drop(columns=list(store.RUN_COLUMNS)).reset_index(drop=True)


@pytest.fixture(scope="module")
def trefoil_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("trefoil")
    df = interlace.sweep(EXAMPLE, out, workers=2, progress=None)
    return out, df


def test_trefoil_orders_by_twists_on_a_local_cluster(trefoil_sweep):
    out, df = trefoil_sweep
    assert len(df) == 24 and df["key"].is_unique
    assert (df["status"] == "ok").all(), df[df["status"] != "ok"][["variant", "error"]]
    assert sorted(df["order"].unique()) == [f"{i:03b}" for i in range(8)]
    # Each layout (end twist) solved Stages I and II once, and its other orders reused
    # them (one may solve them too, on a worker that would otherwise wait: same bits).
    assert all(n >= 6 for n in df.groupby("panels[*].twist_deg[1]")["warm_start"].sum())
    assert df.groupby("panels[*].twist_deg[1]")["energy_II"].nunique().tolist() == [1, 1, 1]
    # The crossing order changes Stage III, and the 120° rotations of the layout map
    # 001 → 100 → 010 onto each other: equal energies up to the solver's tolerance.
    for _, g in df.groupby("panels[*].twist_deg[1]"):
        e = g.set_index("order")["energy_III"]
        assert e.nunique() == 8
        assert e[["001", "010", "100"]].std() < 1e-4 * e.mean()
        assert abs(e["000"] - e["001"]) > 1e-4 * e.mean()
    for key in df["key"]:
        d = out / "variants" / key
        assert (d / "result.json").is_file() and (d / "summary.json").is_file()
    on_disk = pd.read_parquet(out / "table.parquet")
    pd.testing.assert_frame_equal(on_disk, df)
    assert len(pd.read_csv(out / "table.csv")) == 24
    log = (out / "sweep.log").read_text()
    assert "24 variants, 0 stored, 24 to run" in log and "24/24 finished (done 24, failed 0" in log


def test_rerun_recomputes_nothing(trefoil_sweep):
    out, df = trefoil_sweep
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "variants").iterdir()}
    again = interlace.sweep(EXAMPLE, out, workers=2, progress=None)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "variants").iterdir()} == stamps
    pd.testing.assert_frame_equal(again, df)
    assert "24 variants, 24 stored, 0 to run" in (out / "sweep.log").read_text()


def test_sweep_report(trefoil_sweep):
    out, df = trefoil_sweep
    r = subprocess.run(
        [sys.executable, "-m", "interlace", "sweep", "report", str(out), "--best", "3"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    md = (out / "report" / "ranking.md").read_text()
    best = df.sort_values(["max_bending_utilisation", "variant"]).iloc[0]
    first_row = next(line for line in md.splitlines() if line.startswith("| 1 |"))
    assert f"| 1 | {best['variant']} | {best['order']} |" in first_row
    assert (out / "report" / "objective_vs_panels_twist_deg_1.png").is_file()
    assert (out / "report" / "utilisation_by_order.png").is_file()
    assert len(list((out / "report" / "gallery").glob("*.png"))) == 3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_sweep_on_a_scheduler_and_worker_with_failing_variants(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                address,
                "--nthreads",
                "1",
                "--nworkers",
                "1",
                "--memory-limit",
                "2GB",
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        spec = {
            "base": str(ROOT / "examples" / "trefoil.json"),
            "edges": 16,
            "shell": "never",
            "axes": [
                {"crossings": {"orders": ["000", "111"]}},
                # 1 mm: no vertex of the Stage II shapes is that close to a handle, so
                # Stage III refuses the overlap. Invalid on the worker, not in the file.
                {"param": "handle_tolerance", "values": [1.0, 1e-5]},
            ],
        }
        spec_file = tmp_path / "spec.json"
        spec_file.write_text(json.dumps(spec))
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "interlace",
                "sweep",
                str(spec_file),
                "--out",
                str(tmp_path / "out"),
                "--scheduler",
                address,
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        assert f"to run on {address}" in r.stderr
        df = pd.read_parquet(tmp_path / "out" / "table.parquet")
        assert len(df) == 4
        ok, bad = df[df["handle_tolerance"] == 1.0], df[df["handle_tolerance"] == 1e-5]
        assert (ok["status"] == "ok").all()
        assert (bad["status"] == "failed").all()
        assert bad["error"].str.contains("DesignError: overlaps\\[0\\].handle").all()
        assert bad["error"].str.contains("handle_tolerance × length = 1e-05 ×", regex=False).all()
        assert (bad["stage"].isna()).all() and bad["energy_III"].isna().all()
        # The failed variants are stored: a rerun does not try them again.
        for key in bad["key"]:
            assert (
                json.loads((tmp_path / "out" / "variants" / key / "summary.json").read_text())["status"]
                == "failed"
            )
    finally:
        if worker is not None:
            _stop(worker)
        _stop(sched)


def test_a_killed_sweep_resumes_without_loss_or_duplicates(tmp_path):
    spec = json.loads(EXAMPLE.read_text())
    spec.update(base=str(ROOT / "examples" / "trefoil.json"), edges=40)
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(spec))
    cmd = [sys.executable, "-m", "interlace", "sweep", str(spec_file), "--workers", "1", "--quiet"]
    killed, whole = tmp_path / "killed", tmp_path / "whole"

    proc = subprocess.Popen([*cmd, "--out", str(killed)], start_new_session=True)
    done: list[Path] = []
    try:
        deadline = time.monotonic() + 240
        while len(done) < 5 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)
            if (killed / "variants").is_dir():
                done = [p for p in (killed / "variants").iterdir() if not p.name.startswith(".")]
    finally:
        # The sweep, its scheduler and its worker processes share the session's group.
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    finished = {
        p.name: (p / "summary.json").stat().st_mtime_ns
        for p in (killed / "variants").iterdir()
        if not p.name.startswith(".")
    }
    assert 5 <= len(finished) < 24, "the sweep must be killed mid-way"

    subprocess.run([*cmd, "--out", str(killed)], check=True, timeout=600)
    log = (killed / "sweep.log").read_text()
    assert f"24 variants, {len(finished)} stored, {24 - len(finished)} to run" in log
    # Every finished variant was reused as it was.
    for key, stamp in finished.items():
        assert (killed / "variants" / key / "summary.json").stat().st_mtime_ns == stamp
    assert not [p for p in (killed / "variants").iterdir() if p.name.startswith(".")]
    resumed = pd.read_parquet(killed / "table.parquet")
    assert len(resumed) == 24 and resumed["key"].is_unique and list(resumed["variant"]) == list(range(24))

    subprocess.run([*cmd, "--out", str(whole)], check=True, timeout=600)
    pd.testing.assert_frame_equal(_compare(resumed), _compare(pd.read_parquet(whole / "table.parquet")))
