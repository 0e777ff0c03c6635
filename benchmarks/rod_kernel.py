"""Energy + gradient of 20 panels × 100 edges through the Python handle (FFI included).

    .venv/bin/python benchmarks/rod_kernel.py [--repeat 2000]

Prints the median time per energy+gradient evaluation (also in thread CPU time, steadier
on a shared machine), then the median time of one exact Lagrangian Hessian (energy only,
as in an unconstrained solve; also in thread CPU time) as the last-but-one line
hessian_ns_per_vertex=<n>, and last ns_per_vertex=<n> (energy + gradient, wall clock).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from interlace import _core
from interlace.design import Panel
from interlace.stages import circular_arc


def build(rods=20, edges=100):
    s = _core.RodSystem()
    b11, b22, beta, _ = _core.section_stiffness(8e9, 0.3, 0.24, 0.015)
    rng = np.random.default_rng(1)
    for k in range(rods):
        p = Panel(f"P{k}", 8.0, 0.24, 0.015, (0.0, k, 0.0), (6.0, k, 0.0), edges)
        s.add_rod(
            circular_arc(p),
            rng.uniform(-1, 1, edges),
            np.tile(p.n0, (edges, 1)),
            np.full(edges, p.edge_length),
            b11,
            b22,
            beta,
        )
    x = s.initial_x()
    x += 0.01 * rng.standard_normal(len(x))  # a generic, non-equilibrium state
    return s, x, rods * (edges + 1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2000)
    args = ap.parse_args()
    s, x, vertices = build()
    xs = [x, x + 1e-9]  # alternate so the energy/gradient cache never hits
    times, cpu = [], []
    for i in range(args.repeat):
        xi = xs[i % 2]
        t, c = time.perf_counter_ns(), time.thread_time_ns()
        s.energy(xi)
        s.gradient(xi)
        times.append(time.perf_counter_ns() - t)
        cpu.append(time.thread_time_ns() - c)
    med = statistics.median(times)
    lam = np.zeros(s.n_constraints)
    htimes, hcpu = [], []
    for i in range(max(1, args.repeat // 10)):
        xi = xs[i % 2]
        t, c = time.perf_counter_ns(), time.thread_time_ns()
        s.hessian_values(xi, 1.0, lam)
        htimes.append(time.perf_counter_ns() - t)
        hcpu.append(time.thread_time_ns() - c)
    hmed = statistics.median(htimes)
    print(f"rods=20 edges=100 vertices={vertices} repeat={args.repeat}")
    print(f"median energy+gradient: {med / 1e3:.1f} us, exact Hessian: {hmed / 1e3:.1f} us")
    # CPU time of the calling thread: steadier than the wall clock on a shared machine.
    print(f"energy+gradient, thread CPU time: {statistics.median(cpu) / vertices:.1f} ns per vertex")
    print(f"exact Hessian, thread CPU time: {statistics.median(hcpu) / vertices:.1f} ns per vertex")
    print(f"hessian_ns_per_vertex={hmed / vertices:.1f}")
    print(f"ns_per_vertex={med / vertices:.1f}")


if __name__ == "__main__":
    main()
