"""The command line: ``advantage-updating`` (or ``python -m advantage_updating``)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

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


def _reproduce(args: argparse.Namespace) -> int:
    from advantage_updating.reproduce import reproduce

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    figures = ("1", "2") if args.figure == "all" else (args.figure,)
    start = time.perf_counter()
    reproduce(figures, args.preset, args.out, jobs=args.jobs, seed=args.seed)
    out = Path(args.out)
    print(f"wrote {out / 'report.md'} and", end=" ")
    print(", ".join(f"figure{f}.csv/.png" for f in figures), f"in {out}/", end=" ")
    print(f"({time.perf_counter() - start:.0f} s)")
    print((out / "report.md").read_text().split("\n## ")[0])
    return 0


def _deep(args: argparse.Namespace) -> int:
    from advantage_updating import deep

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    specs = deep.runs(args.preset, args.seed)
    done = [0]

    def progress(rows: list[dict[str, object]]) -> None:
        done[0] += 1
        r = rows[-1]
        print(f"[{done[0]}/{len(specs)}] {r['env']} {r['algorithm']} dt={r['dt']} seed={r['seed']}")

    start = time.perf_counter()
    deep.run_preset(args.preset, args.out, jobs=args.jobs, seed=args.seed, progress=progress)
    out = Path(args.out)
    print(f"wrote deep.csv, deep_*.png and deep.md in {out}/ ({time.perf_counter() - start:.0f} s)")
    print((out / "deep.md").read_text())
    return 0


def _add_deep(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    deep = sub.add_parser(
        "deep",
        help="deep advantage updating against SB3's DDPG and SAC at several dt (sb3 extra)",
        description="Train DAU, DDPG and SAC on LQR-v0 (and, with --full, Pendulum-v1 "
        "re-timed) at several time steps with the same budget of physical time; write "
        "deep.csv, learning curves (PNG) and deep.md, a report section.",
    )
    size = deep.add_mutually_exclusive_group()
    size.add_argument(
        "--quick", dest="preset", action="store_const", const="quick", help="a smoke test"
    )
    size.add_argument(
        "--full",
        dest="preset",
        action="store_const",
        const="full",
        help="three seeds, 120 s runs, and Pendulum-v1 (about 9 times the default's work)",
    )
    deep.set_defaults(preset="default")
    deep.add_argument("--out", default="results-deep", help="output directory")
    deep.add_argument(
        "--jobs", type=int, default=None, help="parallel processes (default: all cores)"
    )
    deep.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    deep.set_defaults(run=_deep)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="advantage-updating",
        description="Baird's advantage updating (1994) on the paper's exact LQR benchmark.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Figures 1 and 2 (CSV tables, PNG plots, report.md)",
        description="Reproduce the paper's Figures 1 and 2: learning-rate search for every "
        "configuration, CSV tables, PNG figures and a markdown report comparing each of the "
        "paper's claims with the measurement.",
    )
    rep.add_argument("--figure", choices=["1", "2", "all"], default="all")
    size = rep.add_mutually_exclusive_group()
    size.add_argument(
        "--quick", dest="preset", action="store_const", const="quick", help="about a minute"
    )
    size.add_argument(
        "--full",
        dest="preset",
        action="store_const",
        const="full",
        help="five seeds, ten noise levels, dt down to 1e-7 (about 15 minutes on 2 cores)",
    )
    rep.set_defaults(preset="default")
    rep.add_argument("--out", default="results", help="output directory (default: results)")
    rep.add_argument(
        "--jobs", type=int, default=None, help="parallel processes (default: all cores)"
    )
    rep.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    rep.set_defaults(run=_reproduce)
    solve = sub.add_parser("solve", help="print the exact optimal solution and check it")
    solve.add_argument("--dt", type=float, default=0.03, help="time step (default 0.03)")
    solve.add_argument("--gamma", type=float, default=0.9, help="discount (default 0.9)")
    solve.set_defaults(run=_solve)
    _add_deep(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except ValueError as e:
        parser.error(str(e))
    return 2


if __name__ == "__main__":
    sys.exit(main())
