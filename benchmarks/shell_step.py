"""One full shell step (forces, Newmark update, BVH refit, broad + narrow phase, contour push)
on ~10k triangles through the Python handle.

    .venv/bin/python benchmarks/shell_step.py [--repeat 300] [--panels 3] [--edge 0.046]

The scene: 8 m timber panels (0.24 m x 15 mm) as arched, twisted strips crossing in plan like a
gridshell, so the contact phase has real work. Prints the scene, the median and quartiles,
and, last, ms_per_step=<median>.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from interlace import shell as S


def scene(panels: int, edge: float) -> list[S.StripPanel]:
    n = 80
    out = []
    s = np.linspace(0.0, 1.0, n + 1)
    for k in range(panels):
        along_x = k % 2 == 0
        offset = (k // 2) * 0.9 - 0.45 * (panels // 2)
        a = -3.2 + 6.4 * s
        z = 2.0 * np.sin(np.pi * s) + (0.0 if along_x else 0.05)
        x = np.c_[a, np.full_like(a, offset), z] if along_x else np.c_[np.full_like(a, offset), a, z]
        t = x[1:] - x[:-1]
        t /= np.linalg.norm(t, axis=1)[:, None]
        phi = 0.6 * np.sin(2 * np.pi * (np.arange(n) + 0.5) / n)
        side = np.array([0.0, 1.0, 0.0]) if along_x else np.array([-1.0, 0.0, 0.0])
        g = np.outer(np.cos(phi), side) + np.outer(np.sin(phi), [0.0, 0.0, 1.0])
        m1 = g - t * np.sum(t * g, axis=1)[:, None]
        m1 /= np.linalg.norm(m1, axis=1)[:, None]
        out.append(S.StripPanel(x, m1, 0.24, edge_length=edge))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--panels", type=int, default=3)
    ap.add_argument("--edge", type=float, default=0.046)
    args = ap.parse_args()
    mesh = S.build_mesh(scene(args.panels, args.edge))
    sim = S.simulation(mesh, S.ShellMaterial(thickness=0.015))
    for _ in range(10):  # warm up
        sim.step()
    times = []
    last = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        last = sim.step()
        times.append(time.perf_counter() - t0)
    ms = [t * 1e3 for t in times]
    q = statistics.quantiles(ms, n=4)
    print(f"{mesh.n_triangles} triangles, {mesh.n_vertices} vertices, {args.panels} panels")
    print(
        f"last step: {last['candidate_pairs']} candidate pairs, {last['crossing_pairs']} crossing pairs, "
        f"{last['crossings']} crossings"
    )
    print(
        f"step: median {statistics.median(ms):.3f} ms, quartiles {q[0]:.3f} / {q[2]:.3f} ms over {args.repeat}"
    )
    print(f"ms_per_step={statistics.median(ms):.3f}")


if __name__ == "__main__":
    main()
