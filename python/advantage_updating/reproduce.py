"""``advantage-updating reproduce``: the paper's Figures 1 and 2, their tables and a report.

Three presets trade reach for time: ``quick`` (about a minute, for tests and a first look),
``default`` (within 10 minutes on 2 cores; both figures' shapes) and ``full`` (Figure 2 down
to the dt where the measured speed-up passes the paper's 160,000).
"""

from __future__ import annotations

import os
import platform
import sys
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from advantage_updating import experiments as ex

__all__ = ["PRESETS", "Preset", "report", "reproduce"]


@dataclass(frozen=True)
class Preset:
    """What one run of ``reproduce`` measures (every row with 100 systems, as the paper)."""

    figure1_dt: float
    figure1_noise: tuple[float, ...]
    figure1_max_steps: int
    figure2_dts: tuple[float, ...]
    seeds: tuple[int, ...] = (0,)


PRESETS = {
    # About a minute on 2 cores: both shapes, coarsely.
    "quick": Preset(0.3, (0.0, 0.01, 0.03), 200_000, (1.0, 0.1, 0.01, 1e-3, 1e-4)),
    # A few minutes on 2 cores: three seeds, medians.
    "default": Preset(
        ex.FIGURE1_DT, ex.FIGURE1_NOISE, ex.FIGURE1_MAX_STEPS, ex.FIGURE2_DTS, seeds=(0, 1, 2)
    ),
    # Five seeds, more noise levels, and dt down to 1e-7, past where the paper's speed-up
    # of 160,000 would be (Q-learning diverges there; the report says so).
    "full": Preset(
        ex.FIGURE1_DT,
        (0.0, 0.001, 0.002, 0.003, 0.005, 0.01, 0.02, 0.03, 0.05, 0.1),
        5_000_000,
        tuple(m * 10.0**-k for k in range(0, 8) for m in (1.0, 0.3))[:-1],
        seeds=(0, 1, 2, 3, 4),
    ),
}


class _Progress:
    """A tqdm bar when tqdm is there and the stream is a terminal, else one line per row."""

    def __init__(self, total: int, desc: str) -> None:
        self.bar = None
        try:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="case", file=sys.stderr)
        except ImportError:
            pass
        self.desc, self.total, self.done = desc, total, 0

    def __call__(self, row: dict[str, Any]) -> None:
        self.done += 1
        steps = row["steps_to_learn"]
        msg = (
            f"{row['algorithm']} dt={row['dt']:g} noise={row['reward_noise_std']:g}: "
            f"{'did not learn' if steps is None else f'{steps} steps'} "
            f"(rate {row['learning_rate']})"
        )
        if self.bar is not None:
            self.bar.set_postfix_str(msg, refresh=False)
            self.bar.update(1)
        else:
            print(f"[{self.desc} {self.done}/{self.total}] {msg}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def reproduce(
    figures: Sequence[str] = ("1", "2"),
    preset: str = "default",
    out: str | Path = "results",
    jobs: int | None = None,
    executor: Executor | None = None,
    seed: int = 0,
    plot: bool = True,
) -> dict[str, list[dict[str, Any]]]:
    """Runs the figures, writes ``figure{N}.csv``, ``figure{N}.png`` and ``report.md``."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    p = PRESETS[preset]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tables: dict[str, list[dict[str, Any]]] = {}
    start = time.perf_counter()
    for fig in figures:
        cases: list[ex.Case] = []
        for s in p.seeds:
            if fig == "1":
                cases += ex.figure1_cases(
                    p.figure1_dt, p.figure1_noise, seed + s, max_steps=p.figure1_max_steps
                )
            elif fig == "2":
                cases += ex.figure2_cases(p.figure2_dts, seed + s)
            else:
                raise ValueError(f"figure must be '1' or '2', got {fig!r}")
        bar = _Progress(len(cases), f"figure {fig}")
        try:
            rows = ex.run_cases(cases, executor=executor, jobs=jobs, progress=bar)
        finally:
            bar.close()
        tables[fig] = rows
        ex.write_csv(rows, out / f"figure{fig}.csv")
        if plot:
            from advantage_updating import plotting

            draw = plotting.plot_figure1 if fig == "1" else plotting.plot_figure2
            draw(rows, out / f"figure{fig}.png")
    seconds = time.perf_counter() - start
    (out / "report.md").write_text(report(tables, preset, seconds))
    return tables


def cpu_model() -> str:
    """The CPU's model name (Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _median(values: Sequence[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def _steps(rows: Sequence[dict[str, Any]], algorithm: str, x: str) -> dict[float, float | None]:
    """Median steps to learn over seeds per value of ``x``; None unless every seed learned."""
    groups: dict[float, list[int | None]] = {}
    for r in rows:
        if r["algorithm"] == algorithm:
            groups.setdefault(r[x], []).append(r["steps_to_learn"])
    return {
        k: (None if any(s is None for s in v) else _median([float(s) for s in v if s is not None]))
        for k, v in sorted(groups.items())
    }


def _speedups(rows: Sequence[dict[str, Any]], x: str) -> list[tuple[float, float, float, float]]:
    """(x, AU steps, Q steps, Q / AU) wherever both learned (medians over seeds)."""
    au = _steps(rows, "advantage_updating", x)
    q = _steps(rows, "q_learning", x)
    out = []
    for k in sorted(set(au) & set(q)):
        a, b = au[k], q[k]
        if a is not None and b is not None:
            out.append((k, a, b, b / a))
    return out


def report(tables: dict[str, list[dict[str, Any]]], preset: str, seconds: float) -> str:
    """A markdown report: each of the paper's claims beside the number measured here."""
    f1, f2 = tables.get("1", []), tables.get("2", [])
    seeds = sorted({r["seed"] for rows in tables.values() for r in rows})
    lines = [
        "# Baird (1994), advantage updating: the paper's claims, measured",
        "",
        f"Preset `{preset}`: {seconds:.0f} s wall time on {cpu_model()} "
        f"({os.cpu_count()} cores), Python {platform.python_version()}, seeds {seeds}.",
        "",
        "*Steps to learn*: time steps until the mean |k_hat - k1| of 100 learners falls below "
        "0.01 (gamma = 0.9), each configuration at its fastest learning rate (Q-learning to "
        "two significant digits, advantage updating to one, alpha = beta = omega), medians "
        "over seeds. The tables below give every row; `figure*.csv` hold them with their "
        "seeds and rates, so any row can be rerun with `steps_to_learn`.",
        "",
        "| the paper | measured here |",
        "|---|---|",
    ]
    if f2:
        au = _steps(f2, "advantage_updating", "dt")
        q = _steps(f2, "q_learning", "dt")
        small = [s for d, s in au.items() if 0 < d <= 0.01 and s is not None]
        span = (
            (
                f"{min(small):.0f}"
                if min(small) == max(small)
                else f"{min(small):.0f} to {max(small):.0f}"
            )
            if small
            else ""
        )
        cell = f"{span} steps at every dt <= 0.01" if small else "n/a"
        if au.get(0.0) is not None:
            cell += f", {au[0.0]:.0f} at dt = 0 (continuous time)"
        lines.append(f"| as dt -> 0, advantage updating learns in a constant ~216 steps | {cell} |")
        q_learned = [(d, s) for d, s in q.items() if s is not None]
        small_q = [(d, s * d) for d, s in q_learned if d <= 0.01]
        if small_q:
            lo, hi = min(c for _, c in small_q), max(c for _, c in small_q)
            cell = (
                f"{lo:.1f}/dt to {hi:.1f}/dt steps for {min(d for d, _ in small_q):g} <= dt <= 0.01"
            )
        else:
            cell = "n/a"
        lines.append(f"| Q-learning needs ~10/dt time steps | {cell} |")
        sp = _speedups(f2, "dt")
        failed = sorted(d for d, s in q.items() if s is None)
        if sp:
            d, a, b, ratio = min(sp)
            cell = (
                f"{ratio:,.0f}x ({b:,.0f} vs {a:.0f} steps) at dt = {d:g}, the smallest dt "
                "at which Q-learning learned"
            )
            if failed:
                c = _median([per for _, per in small_q]) if small_q else None
                reasons = {r["failure"] for r in f2 if r["algorithm"] == "q_learning"} - {None}
                cell += (
                    f"; below, at dt = {', '.join(f'{x:g}' for x in failed)}, Q-learning did "
                    f"not learn at any rate ({', '.join(sorted(reasons))}): from weights "
                    "uniform in [-1e-4, 1e-4], a positive u^2 weight w4 puts the maximum over "
                    "[-1, 1] on an end point and feeds w4 back into its own target faster "
                    "than the O(dt) reward pulls it down, once dt < ~1e-4 / 12"
                )
                if c is not None and au.get(0.0):
                    dt_needed = c / (au[0.0] * 160_000)
                    cell += (
                        f". Extrapolating steps = {c:.1f}/dt, the speed-up would pass "
                        f"160,000 at dt ~ {dt_needed:.1g}"
                    )
            lines.append(f"| a speed-up of over 160,000 at the smallest dt simulated | {cell} |")
        at = [s for s in sp if abs(s[0] - 0.03) < 1e-12]
        if at:
            lines.append(
                f"| at dt = 0.03 advantage updating learned about twice as fast | "
                f"{at[0][3]:.2f}x ({at[0][1]:.0f} vs {at[0][2]:.0f} steps) |"
            )
    if f1:
        sp1 = _speedups(f1, "reward_noise_std")
        noisy = [s for s in sp1 if s[0] > 0]
        if noisy:
            best = max(noisy, key=lambda s: s[3])
            dt1 = sorted({r["dt"] for r in f1})
            lines.append(
                "| with noise in the reinforcement, up to 7 times faster | "
                f"up to {best[3]:.1f}x (noise std {best[0]:g}, dt = {dt1[0]:g}); "
                + ", ".join(f"{r:.1f}x at {n:g}" for n, _, _, r in noisy)
                + " |"
            )
    every = _speedups(f2, "dt") + _speedups(f1, "reward_noise_std")
    if every:
        slower = [s for s in every if s[3] < 1]
        cell = (
            "never slower in these runs"
            if not slower
            else f"slower in {len(slower)} of {len(every)} configurations: "
            + ", ".join(f"{s[3]:.2f}x" for s in slower)
        )
        lines.append(f"| advantage updating was never slower than Q-learning | {cell} |")
    for fig, rows in tables.items():
        lines += ["", f"## Figure {fig}", "", _markdown_table(rows)]
    return "\n".join(lines) + "\n"


def _markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    cols = [
        "algorithm",
        "dt",
        "reward_noise_std",
        "seed",
        "learning_rate",
        "steps_to_learn",
        "failure",
        "seconds",
    ]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join("" if r[c] is None else str(r[c]) for c in cols) + " |")
    return "\n".join(out)
