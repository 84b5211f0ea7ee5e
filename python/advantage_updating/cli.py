"""The command line: ``advantage-updating`` (or ``python -m advantage_updating``); its parser
is :func:`build_parser`.

User mistakes (bad options, an output folder that cannot be written) print one line and
exit with status 2; Ctrl-C exits with status 130; neither prints a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from advantage_updating import LQRSolution, discount_integrals

__all__ = ["build_parser", "main"]


class _UserError(Exception):
    """A mistake in the command's arguments, reported by its own parser."""


class _MissingExtra(Exception):
    """An optional dependency the command needs is not installed (one line, status 2)."""


def _discounted_return(k1: float, dt: float, gamma: float, x0: float) -> float:
    """The discounted return of following pi*(x) = -k1 x from x0 with the exact step.

    Each step is x' = x + dt u = (1 - dt k1) x and earns R_dt(x, -k1 x) = -c x^2 (eq. 18,
    with the integrals I0, I1, I2 of ``discount_integrals``), so the return
    Sum_i gamma^(i dt) R_i is the geometric series -c x0^2 / (1 - gamma^dt (1 - dt k1)^2).
    It is summed in decimal arithmetic of ``_digits(dt)`` digits: 1 - gamma^dt (1 - dt k1)^2
    cancels to ~dt, losing log10(1/dt) digits (all of float64's at dt < 1e-16, all of 50
    digits' at dt < 1e-50), and a step-by-step sum of its ~1/dt terms would lose ~1e-16 / dt.
    """
    import decimal

    with decimal.localcontext() as ctx:
        ctx.prec = _digits(dt)
        d = decimal.Decimal
        i0, i1, i2 = (d(v) for v in discount_integrals(dt, gamma))
        k, h = d(k1), d(dt)
        c = i0 - 2 * i1 * k + (i0 + i2) * k * k
        g = (d(gamma).ln() * h).exp()
        s = 1 - h * k
        return float(-c * d(x0) ** 2 / (1 - g * s * s))


def _digits(dt: float) -> int:
    """Decimal digits for ``_discounted_return``: 40 beyond the log10(1/dt) that its
    denominator's cancellation loses (at most ~364, for the smallest float dt)."""
    return 40 + max(0, math.ceil(-math.log10(dt))) if dt > 0 else 40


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
    ret = _discounted_return(s.k1, dt, gamma, x0)
    err = abs(ret - s.value(x0)) / abs(s.value(x0))
    ok = err < 1e-12
    print(
        f"check: following pi* from x0 = {x0} with the exact step returns {ret:.15g} "
        f"(its geometric series in {_digits(dt)}-digit arithmetic), V*(x0) = {s.value(x0):.15g}, "
        f"relative error {err:.1e}: {'OK' if ok else 'FAILED'}"
    )
    shrink = 1.0 - dt * s.k1
    if 0.0 < shrink < 1.0:
        n90 = math.ceil(math.log(0.1) / math.log(shrink))
        print(f"pi* reduces x by 90% in {n90} time steps (the paper: 81 at dt = 0.03, gamma = 0.9)")
    return 0 if ok else 1


def _check_jobs(args: argparse.Namespace) -> None:
    """--jobs from 1 to MAX_JOBS, before any work; more than the cores only gets a note."""
    from advantage_updating.experiments._pool import check_jobs

    try:
        check_jobs(args.jobs)
    except ValueError as e:
        raise _UserError(str(e)) from None
    cores = os.cpu_count() or 1
    if args.jobs is not None and args.jobs > cores:
        print(
            f"note: --jobs {args.jobs} is more than this machine's {cores} cores; the runs "
            "will share them (never more workers than cases are started)",
            file=sys.stderr,
        )


def _check_seed(args: argparse.Namespace, seeds: int, bound: int) -> None:
    """--seed: the run uses seeds --seed ... --seed + seeds - 1, each at most ``bound``."""
    top = bound - (seeds - 1)
    if not 0 <= args.seed <= top:
        why = f" (the run uses {seeds} seeds from it, each at most {bound})" if seeds > 1 else ""
        raise _UserError(f"--seed must be from 0 to {top}{why}, got {args.seed}")


def _check_out(args: argparse.Namespace) -> None:
    """The results folder, before any computing or any word that it will be written (the
    same check as the run's own, which repeats it when it creates its staging folder)."""
    from advantage_updating.experiments._results import check_output

    try:
        check_output(args.out)
    except ValueError as e:
        raise _UserError(str(e)) from None


def _check_dt_min(args: argparse.Namespace) -> None:
    """--dt-min within the supported range (or --force), and what its extension costs."""
    from advantage_updating.experiments import reproduce as rp

    try:
        rp.check_dt_min(args.dt_min, args.force)
    except ValueError as e:
        raise _UserError(str(e)) from None
    if args.dt_min is None or "2" not in _figures(args):
        return
    preset = rp.PRESETS[args.preset]
    added = rp.figure2_dts(preset, args.dt_min)[len(preset.figure2_dts) :]
    if not added:
        return
    ratio = rp.figure2_budget(args.preset, args.dt_min, args.maximizer) / rp.figure2_budget(
        args.preset, None, args.maximizer
    )
    print(
        f"note: --dt-min {args.dt_min:g} adds {len(added)} time step"
        f"{'s' if len(added) != 1 else ''} to Figure 2 (down to dt = {added[-1]:g}); its step "
        f"budget, and with it its wall time, grows about {ratio:,.1f}-fold (Q-learning's "
        "budget grows like 1/dt)",
        file=sys.stderr,
    )


def _figures(args: argparse.Namespace) -> tuple[str, ...]:
    return ("1", "2") if args.figure == "all" else (args.figure,)


def _reproduce(args: argparse.Namespace) -> int:
    from advantage_updating.experiments.reproduce import PRESETS, reproduce

    _check_jobs(args)
    _check_seed(args, max(PRESETS[args.preset].seeds) + 1, 2**64 - 1)
    _check_out(args)
    _check_dt_min(args)
    figures = _figures(args)
    start = time.perf_counter()
    print(
        f"reproduce: preset {args.preset}, figures {', '.join(figures)}, readings "
        f"{args.maximizer}; writing to {args.out}/ when done",
        file=sys.stderr,
    )
    try:
        reproduce(
            figures,
            args.preset,
            args.out,
            jobs=args.jobs,
            seed=args.seed,
            maximizers=args.maximizer,
            dt_min=args.dt_min,
            force=args.force,
        )
    except ValueError as e:
        raise _UserError(str(e)) from None
    out = Path(args.out)
    print(f"wrote {out / 'report.md'} and", end=" ")
    print(", ".join(f"figure{f}.csv/.png" for f in figures), f"in {out}/", end=" ")
    print(f"({time.perf_counter() - start:.0f} s)")
    print((out / "report.md").read_text().split("\n## ")[0])
    return 0


def _deep(args: argparse.Namespace) -> int:
    from advantage_updating.experiments import deep

    _check_jobs(args)
    # SB3 seeds numpy's legacy generator, which takes seeds below 2**32.
    _check_seed(args, deep.seed_span(args.preset), 2**32 - 1)
    _check_out(args)
    try:
        deep._require_sb3()
    except ModuleNotFoundError as e:
        raise _MissingExtra(str(e)) from None
    total = deep.count(args.preset)
    done = [0]

    def progress(rows: list[dict[str, object]]) -> None:
        done[0] += 1
        r = rows[-1]
        variant = "" if r["variant"] == "plain" else f" {r['variant']}"
        what = f"{r['env']} {r['algorithm']}{variant} dt={r['dt']} seed={r['seed']}"
        print(f"[{done[0]}/{total}] {what} {r['protocol']} {r['stage']}")

    start = time.perf_counter()
    print(
        f"deep: preset {args.preset}, {total} runs; writing to {args.out}/ when done",
        file=sys.stderr,
        flush=True,
    )
    try:
        deep.run_preset(args.preset, args.out, jobs=args.jobs, seed=args.seed, progress=progress)
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] not in deep.SB3_MODULES:
            raise
        raise _MissingExtra(str(e)) from None
    except ValueError as e:
        raise _UserError(str(e)) from None
    out = Path(args.out)
    print(f"wrote deep.csv, deep_*.png and deep.md in {out}/ ({time.perf_counter() - start:.0f} s)")
    print((out / "deep.md").read_text())
    return 0


def _preset_options(
    cmd: argparse.ArgumentParser, full: str, out: str
) -> argparse._MutuallyExclusiveGroup:
    """--quick / --full (else the default preset), --out and --jobs; returns the group of
    --quick and --full, for a command's other presets."""
    size = cmd.add_mutually_exclusive_group()
    size.add_argument(
        "--quick", dest="preset", action="store_const", const="quick", help="a smoke test"
    )
    size.add_argument("--full", dest="preset", action="store_const", const="full", help=full)
    cmd.set_defaults(preset="default")
    _out_and_jobs(cmd, out)
    return size


def _out_and_jobs(cmd: argparse.ArgumentParser, out: str) -> None:
    """--out and --jobs, the same for every experiment command."""
    from advantage_updating.experiments._pool import MAX_JOBS
    from advantage_updating.experiments._results import OUT_HELP

    cmd.add_argument("--out", default=out, help=f"{OUT_HELP} (default: {out})")
    cmd.add_argument(
        "--jobs",
        type=int,
        default=None,
        help=f"parallel processes, 1 to {MAX_JOBS} (default: all cores; never more than the runs)",
    )


def _lq(args: argparse.Namespace) -> int:
    from advantage_updating.experiments import lq

    _check_jobs(args)
    _check_out(args)
    start = time.perf_counter()
    print(
        f"lq: preset {args.preset}; writing to {args.out}/ when done", file=sys.stderr, flush=True
    )

    def progress(line: str) -> None:
        print(f"[{time.perf_counter() - start:5.0f} s] {line}", file=sys.stderr, flush=True)

    try:
        lq.run_preset(args.preset, args.out, jobs=args.jobs, progress=progress)
    except ValueError as e:
        raise _UserError(str(e)) from None
    out = Path(args.out)
    print(f"wrote {', '.join(lq.OUTPUTS)} in {out}/ ({time.perf_counter() - start:.0f} s)")
    print((out / "lq.md").read_text().split("\n## Steps to learn")[0])
    return 0


def _add_lq(
    sub: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    cmd = sub.add_parser(
        "lq",
        help="Figure 2 for n-dimensional systems (the double integrator, random 4x2 systems)",
        description="Steps to learn against dt for the paper's two algorithms, in its direct "
        "form and Baird's (1995) residual forms, and for advantage learning, with the paper's "
        "rate search, on the paper's system, two decoupled copies of it, the double "
        "integrator and a random 4-state, 2-input system (the last two also in a variant "
        "whose optimal action stays in the box), under the linear reading; and the "
        "mean-field stability of each learner's fixed point, over beta/alpha and phi. Writes "
        "lq_figure2.csv, lq_stability.csv, lq_stability_sweep.csv, lq_figure2.png and lq.md "
        "(a report section).",
    )
    _preset_options(
        cmd,
        "five dt from 0.1 to 0.001 (to 0.003 on the 4 x 2 systems), three seeds on paper, "
        "double_integrator_r20 and double_integrator, twice advantage updating's step budget",
        "results-lq",
    )
    cmd.set_defaults(run=_lq)
    return cmd


def _add_deep(
    sub: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    deep = sub.add_parser(
        "deep",
        help="deep advantage updating against SB3's DDPG and SAC at several dt (sb3 extra)",
        description="Train DAU, DDPG and SAC on LQR-v0 (and, with --full, Pendulum-v1 "
        "re-timed) at several time steps with the same budget of physical time; write "
        "deep.csv, learning curves and LQR-v0's final gains (PNG) and deep.md, a report "
        "section.",
    )
    from advantage_updating.experiments.deep import PRESETS

    presets = _preset_options(
        deep,
        "the authors' benchmarks: Pendulum-v1 and CartPole-v1 (DAU against DQN) re-timed, "
        "dt over 20x, both protocols, 3 seeds, 300 s runs",
        "results-deep",
    )
    presets.add_argument(
        "--preset",
        dest="preset",
        choices=sorted(PRESETS),
        help="a preset by name: tiny (the plumbing, seconds), quick, default (the fair "
        "protocol on LQR-v0: tuned and package defaults, 180 s runs, 3 seeds), full, "
        "failures (DAU's failure rate per variant, 20 seeds per dt), failures-tiny",
    )
    deep.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    deep.set_defaults(run=_deep)
    return deep


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: ``advantage-updating`` and its subcommands (``reproduce``,
    ``solve``, ``deep``, ``lq``), each a subparser of its one subparsers action."""
    return _parser()[0]


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The parser and each subcommand's own (which reports that command's user errors)."""
    parser = argparse.ArgumentParser(
        prog="advantage-updating",
        description="Baird's advantage updating (1994) on the paper's exact LQR benchmark.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Figures 1 and 2 (CSV tables, PNG plots, report.md)",
        description="Reproduce the paper's Figures 1 and 2 under both readings of its greedy "
        "action: learning-rate search for every configuration, CSV tables, PNG figures and a "
        "markdown report comparing each of the paper's claims with the measurement.",
    )
    rep.add_argument(
        "--figure",
        choices=["1", "2", "all"],
        default="all",
        help="Figure 1 (steps to learn against reward noise), Figure 2 (against dt) or all "
        "(default)",
    )
    size = rep.add_mutually_exclusive_group()
    size.add_argument(
        "--quick",
        dest="preset",
        action="store_const",
        const="quick",
        help="a reduced run for a first look (about 35 s on 2 cores)",
    )
    size.add_argument(
        "--full",
        dest="preset",
        action="store_const",
        const="full",
        help="five seeds (two below dt = 1e-5), eight noise levels, dt down to 1e-7 (1e-5 "
        "under the box reading, where Q-learning stops learning); 833 s measured on 2 cores "
        "(the docs' paper page, docs/paper.md, has the presets' wall times)",
    )
    rep.set_defaults(preset="default")
    rep.add_argument(
        "--maximizer",
        choices=["box", "linear", "both"],
        default="both",
        help="the reading of the paper's greedy action: the true maximum over [-1, 1] (box), "
        "the linear policy's clipped action (linear), or both (default)",
    )
    rep.add_argument(
        "--dt-min",
        type=float,
        default=None,
        metavar="DT",
        help="extend Figure 2 by half decades down to DT, in [1e-8, 1] (e.g. 3e-8; each half "
        "decade costs about three times the one before, Q-learning's runs there minutes "
        "each: the run says how much its Figure 2 grows before it starts)",
    )
    rep.add_argument(
        "--force",
        action="store_true",
        help="run a --dt-min below 1e-8 (where Q-learning cannot learn within its step "
        "budget, and each dt costs hours) rather than refuse it",
    )
    _out_and_jobs(rep, "results")
    rep.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    rep.set_defaults(run=_reproduce)
    solve = sub.add_parser(
        "solve",
        help="print the exact optimal solution and check it",
        description="Print the exact optimal solution k1, k2, k3 for (dt, gamma) and check "
        "it: the discounted return of following pi* equals V*.",
    )
    solve.add_argument("--dt", type=float, default=0.03, help="time step (default 0.03)")
    solve.add_argument("--gamma", type=float, default=0.9, help="discount (default 0.9)")
    solve.set_defaults(run=_solve)
    deep = _add_deep(sub)
    lq = _add_lq(sub)
    return parser, {"reproduce": rep, "solve": solve, "deep": deep, "lq": lq}


class _Terminated(BaseException):
    """SIGTERM, raised where the program is so that cleanup runs as for Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    parser, commands = _parser()
    args = parser.parse_args(argv)
    own = commands[args.command]
    # `kill` (a scheduler, a supervisor) stops a run as Ctrl-C does: workers stopped,
    # staging folder removed, the previous results left in place.
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return _run(args, own)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old)


def _run(args: argparse.Namespace, own: argparse.ArgumentParser) -> int:
    try:
        return int(args.run(args))
    except _UserError as e:
        own.error(str(e))
    except _MissingExtra as e:
        print(f"{own.prog}: error: {e}", file=sys.stderr)
    except ValueError as e:  # bad numbers for the solution (dt, gamma)
        own.error(str(e))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("terminated", file=sys.stderr)
        return 143
    except BrokenPipeError:
        # The reader went away (`... | head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return 2
