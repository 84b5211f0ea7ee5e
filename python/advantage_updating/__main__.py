"""The command line: ``advantage-updating`` (or ``python -m advantage_updating``)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import numpy as np

from advantage_updating import LQRSolution, lqr_step


def _solve(args: argparse.Namespace) -> int:
    dt, gamma = args.dt, args.gamma
    s = LQRSolution(dt, gamma)
    print(f"Exact optimal solution of the paper's LQR (dt = {dt:g}, gamma = {gamma:g}):")
    print(f"  pi*(x) = -k1 x           k1 = {s.k1:.15g}")
    print(f"  V*(x)  = -k2 x^2         k2 = {s.k2:.15g}")
    print(f"  A*(x,u) = -k3 (k1 x + u)^2  k3 = {s.k3:.15g}")
    c = LQRSolution(0.0, gamma)
    print(f"  continuous time (dt = 0): k1 = k2 = {c.k1:.15g}, k3 = 1")
    if dt == 0:
        return 0
    # The check: follow pi* with the exact step; the discounted return must be V*(x0).
    x0 = 0.5
    x, ret, disc, steps = np.array(x0), 0.0, 1.0, 0
    while disc * float(x) ** 2 > 1e-20 and steps < 10_000_000:
        x, r = lqr_step(x, -s.k1 * x, dt, gamma)
        ret += disc * r
        disc *= gamma**dt
        steps += 1
    err = abs(ret - s.value(x0)) / abs(s.value(x0))
    ok = err < 1e-12
    print(
        f"check: following pi* from x0 = {x0} for {steps} steps returns {ret:.15g}, "
        f"V*(x0) = {s.value(x0):.15g}, relative error {err:.1e}: {'OK' if ok else 'FAILED'}"
    )
    shrink = 1.0 - dt * s.k1
    if 0.0 < shrink < 1.0:
        n90 = math.ceil(math.log(0.1) / math.log(shrink))
        print(f"pi* reduces x by 90% in {n90} time steps (the paper: 81 at dt = 0.03, gamma = 0.9)")
    return 0 if ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="advantage-updating",
        description="Baird's advantage updating (1994) on the paper's exact LQR benchmark.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="print the exact optimal solution and check it")
    solve.add_argument("--dt", type=float, default=0.03, help="time step (default 0.03)")
    solve.add_argument("--gamma", type=float, default=0.9, help="discount (default 0.9)")
    solve.set_defaults(run=_solve)
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except ValueError as e:
        parser.error(str(e))
    return 2


if __name__ == "__main__":
    sys.exit(main())
