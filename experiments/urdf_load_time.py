"""Time to load a long URDF chain with :func:`qpik.robots.from_urdf`: linear in the links.

For each size ``N`` a URDF file of ``N`` revolute joints in a chain (``N + 1`` links, each joint
0.01 m above the previous one, every fourth joint followed by a fixed flange link, so the file
has ``N + N // 4`` joints) is written to a temporary directory and loaded ``--reps`` times, the
tip being the last link; the table gives the median and the fastest load [s] (wall clock), the
median CPU time of the process [s] (less sensitive to other processes on a shared machine) and
the time per joint [µs], which is flat when loading is linear. The first load of a process
(the kernels' compilation or cache load, done once per process) is not timed.

    python -m experiments.urdf_load_time [--sizes 1000 10000 30000] [--reps 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from qpik.robots import from_urdf


def chain_urdf(n: int) -> str:
    """A chain of ``n`` revolute joints about alternating y and z axes, a fixed flange after
    every fourth one; tip link ``tip``."""
    parts = ['<?xml version="1.0"?>', '<robot name="long_chain">', '<link name="l0"/>']
    link = "l0"
    for i in range(n):
        child = f"l{i + 1}"
        axis = "0 1 0" if i % 2 else "0 0 1"
        parts.append(f'<link name="{child}"/>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{link}"/>'
            f'<child link="{child}"/><origin xyz="0 0 0.01" rpy="0 0 0"/>'
            f'<axis xyz="{axis}"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>'
        )
        link = child
        if i % 4 == 3:
            flange = f"f{i}"
            parts.append(f'<link name="{flange}"/>')
            parts.append(
                f'<joint name="fix{i}" type="fixed"><parent link="{link}"/>'
                f'<child link="{flange}"/><origin xyz="0 0 0.002" rpy="0 0 0.1"/></joint>'
            )
            link = flange
    parts.append('<link name="tip"/>')
    parts.append(
        f'<joint name="tool" type="fixed"><parent link="{link}"/><child link="tip"/>'
        '<origin xyz="0 0 0.05"/></joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 30000])
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        warm = Path(tmp) / "warm.urdf"
        warm.write_text(chain_urdf(10), encoding="utf-8")
        from_urdf(warm, "tip", a_max=1.0)  # compile / load the kernels once
        print(
            "| joints | links | median load [s] | fastest [s] | median CPU [s] | per joint [µs] |"
        )
        print("| --- | --- | --- | --- | --- | --- |")
        for n in args.sizes:
            path = Path(tmp) / f"chain{n}.urdf"
            path.write_text(chain_urdf(n), encoding="utf-8")
            times, cpu = [], []
            for _ in range(args.reps):
                t0, c0 = time.perf_counter(), time.process_time()
                robot = from_urdf(path, "tip", a_max=1.0)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            assert robot.n == n
            med, links = statistics.median(times), n + 1 + n // 4 + 1
            row = f"| {n} | {links} | {med:.3f} | {min(times):.3f} | {statistics.median(cpu):.3f}"
            print(f"{row} | {1e6 * med / n:.1f} |")


if __name__ == "__main__":
    main()
