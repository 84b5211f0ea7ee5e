"""The dt-sweep of deep RL algorithms: DAU against stable-baselines3's DDPG and SAC.

The hypothesis (Tallec, Blier and Ollivier 2019, after Baird 1994): with every rate stated
per second of physical time, deep advantage updating learns alike at every time step dt,
while Q-function methods (DDPG, SAC) degrade as dt shrinks, since their Q(s, a) keeps only
an O(dt) trace of the action.

Every run gets the same budget of *physical* time (seconds of experience), at every dt, and
every algorithm the same number of gradient steps per second (``UPDATES_PER_SECOND``, the
same ``train_freq`` and ``gradient_steps``), the same networks and batch size, a discount
of gamma per second (gamma**dt per step) and one second of experience before learning.
DAU runs with its defaults except the learning-rate schedule; DDPG and SAC with
stable-baselines3's learning rates and their own exploration, DDPG's noise being the same
Ornstein-Uhlenbeck process in physical time as DAU's (independent noise per step would
explore less at small dt). Nothing is tuned per dt.

- ``LQR-v0`` (Baird's LQR, gamma = 0.9): every ``budget / evals`` seconds the deterministic
  policy is measured: its gain (least-squares u = -k x on [-0.5, 0.5]) against k1, and its
  discounted return from x0 in {-0.8, -0.4, 0.3, 0.6} over ``EVAL_TIME`` seconds, with the
  exact dynamics, divided by V*(x0) (1 is optimal; costs are negative, so larger is worse).
- ``Pendulum-v1`` re-timed by :class:`~advantage_updating.wrappers.TimeStep`: the return of
  the deterministic policy over one 10 s episode (reward per second kept), mean over five
  fixed initial states.

Runs go to any :class:`concurrent.futures.Executor` (by default a process pool over the
local cores; a ``dask.distributed`` client's executor works too); each run uses one torch
thread (:data:`TORCH_THREADS`), measured fastest on two shared cores.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from advantage_updating.experiments import _results
from advantage_updating.experiments._pool import _local_pool, check_jobs

__all__ = [
    "OUTPUTS",
    "PRESETS",
    "Run",
    "plot_curves",
    "plot_final",
    "read_csv",
    "report",
    "run",
    "run_preset",
    "runs",
    "sweep",
    "write_csv",
]

ALGORITHMS = ("dau", "ddpg", "sac")
#: The files a run writes into its folder; only these are ever replaced or removed there.
OUTPUTS = ("deep.csv", "deep_lqr.png", "deep_lqr_gain.png", "deep_pendulum.png", "deep.md")
LABELS = {"dau": "DAU", "ddpg": "DDPG", "sac": "SAC"}
GAMMA = {"lqr": 0.9, "pendulum": 0.8}  # per second (Pendulum: 0.99 per step at 0.05 s ~ 0.8)
UPDATES_PER_SECOND = 50.0
NET_ARCH = [64, 64]
BATCH_SIZE = 64
EVAL_TIME = 6.0  # seconds of an LQR evaluation episode (x has fallen below 1% of x0)
LQR_X0 = (-0.8, -0.4, 0.3, 0.6)
LQR_EPISODE_TIME = 3.0
PENDULUM_EVAL_SEEDS = (0, 1, 2, 3, 4)
TORCH_THREADS = 1

#: name -> (environments and their dt, seeds, physical-time budget per env (s), evals)
PRESETS: dict[str, dict[str, Any]] = {
    "quick": {"dts": {"lqr": (0.1, 0.03)}, "seeds": 1, "budget": {"lqr": 2.0}, "evals": 2},
    "default": {
        "dts": {"lqr": (0.1, 0.03, 0.01, 0.003)},
        "seeds": 2,
        "budget": {"lqr": 60.0},
        "evals": 6,
    },
    "full": {
        "dts": {"lqr": (0.1, 0.03, 0.01, 0.003), "pendulum": (0.05, 0.01, 0.002)},
        "seeds": 3,
        "budget": {"lqr": 120.0, "pendulum": 300.0},
        "evals": 10,
    },
}


@dataclass(frozen=True)
class Run:
    """One training run: ``algorithm`` on ``env`` at time step ``dt`` for ``budget``
    seconds of physical time, measured ``evals`` times along the way."""

    env: str
    algorithm: str
    dt: float
    seed: int
    budget: float
    evals: int


def runs(preset: str = "default", seed: int = 0) -> list[Run]:
    """The runs of a preset ("quick", "default", "full"), seeds ``seed``, ``seed + 1``..."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    p = PRESETS[preset]
    return [
        Run(env, algo, dt, seed + s, p["budget"][env], p["evals"])
        for env, dts in p["dts"].items()
        for dt in dts
        for algo in ALGORITHMS
        for s in range(p["seeds"])
    ]


# -- one run ----------------------------------------------------------------------------


def _dau_learning_rate(progress_remaining: float) -> float:
    return 0.3 * progress_remaining  # per second, decaying linearly to 0 (as the tests)


def _make_env(run: Run) -> Any:
    if run.env == "lqr":
        from advantage_updating import LQREnv

        return LQREnv(dt=run.dt, gamma=GAMMA["lqr"], episode_time=LQR_EPISODE_TIME)
    if run.env == "pendulum":
        import gymnasium

        from advantage_updating.envs.wrappers import TimeStep

        return TimeStep(gymnasium.make("Pendulum-v1"), dt=run.dt)
    raise ValueError(f"env must be 'lqr' or 'pendulum', got {run.env!r}")


def _make_model(run: Run, env: Any) -> Any:
    from stable_baselines3 import DDPG, SAC

    from advantage_updating.dau import DAU, OrnsteinUhlenbeckNoise, update_schedule

    gamma = GAMMA[run.env]
    if run.algorithm == "dau":
        return DAU(
            "MlpPolicy",
            env,
            dt=run.dt,
            gamma=gamma,
            learning_rate=_dau_learning_rate,
            updates_per_second=UPDATES_PER_SECOND,
            batch_size=BATCH_SIZE,
            policy_kwargs={"net_arch": NET_ARCH},
            seed=run.seed,
        )
    # The same updates per second as DAU's, and one second before learning.
    train_freq, gradient_steps = update_schedule(run.dt, UPDATES_PER_SECOND)
    common: dict[str, Any] = dict(
        gamma=gamma**run.dt,
        train_freq=train_freq,
        gradient_steps=gradient_steps,
        learning_starts=math.ceil(1.0 / run.dt),
        batch_size=BATCH_SIZE,
        policy_kwargs={"net_arch": NET_ARCH},
        seed=run.seed,
    )
    if run.algorithm == "ddpg":
        dim = int(np.prod(env.action_space.shape))
        noise = OrnsteinUhlenbeckNoise(dim, run.dt, std=0.3, time=0.3)
        return DDPG("MlpPolicy", env, action_noise=noise, **common)
    if run.algorithm == "sac":
        return SAC("MlpPolicy", env, **common)
    raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {run.algorithm!r}")


def _lqr_measure(model: Any, dt: float) -> dict[str, float]:
    from advantage_updating import LQRSolution, lqr_step

    sol = LQRSolution(dt, GAMMA["lqr"])
    x = np.linspace(-0.5, 0.5, 21, dtype=np.float32)[:, None]
    u, _ = model.predict(x, deterministic=True)
    k = -float(x[:, 0] @ u[:, 0] / (x[:, 0] @ x[:, 0]))
    xs = np.array(LQR_X0)
    ret, disc, g = np.zeros_like(xs), 1.0, GAMMA["lqr"] ** dt
    for _ in range(math.ceil(EVAL_TIME / dt)):
        u, _ = model.predict(xs.astype(np.float32)[:, None], deterministic=True)
        xs, r = lqr_step(xs, np.clip(u[:, 0].astype(np.float64), -1.0, 1.0), dt, GAMMA["lqr"])
        ret += disc * r
        disc *= g
    ratio = float(np.mean(ret / sol.value(np.array(LQR_X0))))
    return {"gain": k, "k1": sol.k1, "return_ratio": ratio}


def _pendulum_measure(model: Any, dt: float) -> dict[str, float]:
    import gymnasium

    from advantage_updating.envs.wrappers import TimeStep

    envs = [TimeStep(gymnasium.make("Pendulum-v1"), dt=dt) for _ in PENDULUM_EVAL_SEEDS]
    obs = np.stack([e.reset(seed=s)[0] for e, s in zip(envs, PENDULUM_EVAL_SEEDS, strict=True)])
    ret = np.zeros(len(envs))
    done = np.zeros(len(envs), dtype=bool)
    while not done.all():
        actions, _ = model.predict(obs, deterministic=True)
        for i, e in enumerate(envs):
            if not done[i]:
                o, r, te, tr, _ = e.step(actions[i])
                obs[i], ret[i], done[i] = o, ret[i] + float(r), te or tr
    return {"return": float(ret.mean())}


def run(spec: Run) -> list[dict[str, Any]]:
    """Trains one model and returns one row per measurement (``evals`` of them, at equal
    intervals of physical time)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(TORCH_THREADS)
    start = time.perf_counter()
    env = _make_env(spec)
    model = _make_model(spec, env)
    total = round(spec.budget / spec.dt)
    marks = {round(total * (i + 1) / spec.evals) for i in range(spec.evals)}
    measure = _lqr_measure if spec.env == "lqr" else _pendulum_measure
    rows: list[dict[str, Any]] = []

    class Measure(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps in marks:
                row = {**asdict(spec), "steps": self.num_timesteps}
                row["time"] = round(self.num_timesteps * spec.dt, 6)
                row.update(measure(self.model, spec.dt))
                row["seconds"] = round(time.perf_counter() - start, 2)
                rows.append(row)
            return True

    model.learn(total, callback=Measure())
    return rows


# -- the sweep --------------------------------------------------------------------------


def sweep(
    specs: Iterable[Run],
    executor: Executor | None = None,
    jobs: int | None = None,
    progress: Callable[[list[dict[str, Any]]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs every spec, in parallel, and returns all rows in the order of ``specs``.

    ``executor``: any :class:`concurrent.futures.Executor`; by default a process pool over
    ``jobs`` local cores (all of them, never more than the specs; a pool of one worker for
    ``jobs=1``), whose workers are killed at once on Ctrl-C or SIGTERM and die with this
    process. ``progress`` is called with
    each finished run's rows.
    """
    specs = list(specs)
    check_jobs(jobs)
    try:
        if executor is None:
            _require_sb3()
            # Worker processes even for one job: Ctrl-C then stops a run at once (the
            # worker is killed), and the caller never loads torch, whose teardown alone
            # takes 1-2.5 s at exit on two busy cores, nor has its thread count changed.
            jobs = min(jobs or os.cpu_count() or 1, max(len(specs), 1))
            with _local_pool(jobs) as pool:
                return _collect(pool, specs, progress)
        return _collect(executor, specs, progress)
    except ModuleNotFoundError as e:  # the extra missing in a worker (or on a cluster)
        if (e.name or "").split(".")[0] in SB3_MODULES:
            raise _missing_sb3(e.name or "") from None
        raise


def _collect(
    executor: Executor,
    specs: Sequence[Run],
    progress: Callable[[list[dict[str, Any]]], None] | None,
) -> list[dict[str, Any]]:
    # Longest first (more environment steps at small dt), so that the pool ends evenly.
    order = sorted(range(len(specs)), key=lambda i: specs[i].budget / specs[i].dt, reverse=True)
    futures = {i: executor.submit(run, specs[i]) for i in order}
    try:
        results: dict[int, list[dict[str, Any]]] = {}
        for i in order:
            results[i] = futures[i].result()
            if progress:
                progress(results[i])
        return [row for i in range(len(specs)) for row in results[i]]
    finally:
        for f in futures.values():
            f.cancel()


#: The modules of the ``sb3`` extra that the runs import.
SB3_MODULES = ("torch", "stable_baselines3")


def _missing_sb3(name: str) -> ModuleNotFoundError:
    return ModuleNotFoundError(
        f"the deep experiment needs the sb3 extra (stable-baselines3 and torch), and "
        f"{name} cannot be imported: pip install 'advantage-updating[sb3]'",
        name=name,
    )


def _require_sb3() -> None:
    """ModuleNotFoundError naming the ``sb3`` extra unless torch and stable-baselines3 can be
    found, before any run starts (a worker would report it as a long traceback)."""
    import importlib.util

    for name in SB3_MODULES:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise _missing_sb3(name)


COLUMNS = (
    "env",
    "algorithm",
    "dt",
    "seed",
    "budget",
    "evals",
    "steps",
    "time",
    "gain",
    "k1",
    "return_ratio",
    "return",
    "seconds",
)


def write_csv(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Writes the rows; empty cells stand for measurements the env does not have."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(COLUMNS), extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in COLUMNS})
    return path


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Reads a table written by :func:`write_csv`, numbers restored."""
    ints = {"seed", "evals", "steps"}
    rows = []
    with Path(path).open(newline="") as f:
        for raw in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if v == "":
                    row[k] = None
                elif k in ints:
                    row[k] = int(v)
                elif k in ("env", "algorithm"):
                    row[k] = v
                else:
                    row[k] = float(v)
            rows.append(row)
    return rows


# -- plots ------------------------------------------------------------------------------


def _metric(env: str) -> tuple[str, str]:
    if env == "lqr":
        return "return_ratio", "return / V*(x0)  (1 = optimal)"
    return "return", "return over a 10 s episode"


def _curves(
    rows: Sequence[dict[str, Any]], env: str, algo: str, key: str
) -> dict[float, tuple[list[float], list[float], list[float], list[float], int]]:
    """dt -> (times, median over seeds, min, max, number of seeds)."""
    by: dict[float, dict[float, list[float]]] = {}
    for r in rows:
        if r["env"] == env and r["algorithm"] == algo and r.get(key) is not None:
            by.setdefault(r["dt"], {}).setdefault(r["time"], []).append(r[key])
    out = {}
    for dt, ts in sorted(by.items()):
        t = sorted(ts)
        out[dt] = (
            t,
            [float(np.median(ts[x])) for x in t],
            [float(min(ts[x])) for x in t],
            [float(max(ts[x])) for x in t],
            max(len(v) for v in ts.values()),
        )
    return out


def plot_curves(
    rows: Sequence[dict[str, Any]], env: str = "lqr", path: str | os.PathLike[str] | None = None
) -> Any:
    """Learning curves against physical time, one panel per algorithm (two columns, shared
    axes), dt as colour: the median over seeds as the line, the range over them (min to
    max) as the band."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from advantage_updating import plotting

    plt = plotting._pyplot()
    key, label = _metric(env)
    algos = [a for a in ALGORITHMS if any(r["algorithm"] == a and r["env"] == env for r in rows)]
    dts = sorted({r["dt"] for r in rows if r["env"] == env})
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(dts), 1)))
    fig, axes, strips, spare = plotting._grid(len(algos), strip=0, row=2.7)
    seeds = 1
    for ax, algo in zip(axes, algos, strict=True):
        for dt, (t, med, lo, hi, n) in _curves(rows, env, algo, key).items():
            colour = colours[dts.index(dt)]
            ax.plot(t, med, marker="o", ms=3, color=colour)
            if n > 1:
                ax.fill_between(t, lo, hi, color=colour, alpha=0.15, linewidth=0)
            seeds = max(seeds, n)
        ax.set_title(LABELS[algo])
        ax.set_xlabel("physical time of experience (s)")
        ax.grid(True, which="major", alpha=0.3)
        if env == "lqr":
            ax.set_yscale("log")
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
    plotting._outer(axes, strips, label)
    handles: list[Any] = [
        Line2D([], [], marker="o", ms=3, color=colours[i], label=f"dt = {dt:g}")
        for i, dt in enumerate(dts)
    ]
    if seeds > 1:
        text = f"line: median of {seeds} seeds; band: min to max"
        handles.append(Patch(color="0.5", alpha=0.3, lw=0, label=text))
    else:
        handles.append(Line2D([], [], color="none", label="one seed: no spread to show"))
    if env == "lqr":
        handles.append(Line2D([], [], color="k", lw=0.8, ls=":", label="optimal (V*)"))
    if spare is not None:
        spare.legend(handles=handles, loc="center", frameon=False)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncols=3, frameon=False)
    fig.suptitle(f"{'LQR-v0' if env == 'lqr' else 'Pendulum-v1 (TimeStep)'}: learning per second")
    return plotting._save(fig, path)


def _final(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The last measurement of each run."""
    last: dict[tuple[Any, ...], dict[str, Any]] = {}
    for r in rows:
        k = (r["env"], r["algorithm"], r["dt"], r["seed"])
        if k not in last or r["steps"] > last[k]["steps"]:
            last[k] = r
    return list(last.values())


def plot_final(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None) -> Any:
    """LQR: the final gain of every run (one point per seed) against dt, with k1."""
    from advantage_updating import plotting

    final = [r for r in _final(rows) if r["env"] == "lqr"]
    fig, (ax,), _, _ = plotting._grid(1, strip=0, row=3.0)
    markers = {"dau": "o", "ddpg": "s", "sac": "^"}
    for i, algo in enumerate(ALGORITHMS):
        pts = [r for r in final if r["algorithm"] == algo]
        if pts:
            shift = 1.0 + 0.06 * (i - 1)  # side by side on the log axis
            ax.scatter(
                [r["dt"] * shift for r in pts],
                [r["gain"] for r in pts],
                label=LABELS[algo],
                s=22,
                marker=markers.get(algo, "o"),
            )
    ks = sorted({(r["dt"], r["k1"]) for r in final})
    if ks:
        ax.plot([d for d, _ in ks], [k for _, k in ks], "k--", lw=1, label="k1 (optimal)")
        ax.set_xscale("log")
        ax.set_xticks([d for d, _ in ks], [f"{d:g}" for d, _ in ks])
        ax.minorticks_off()
    ax.set_xlabel("dt (s)")
    ax.set_ylabel("learned gain k (u = -k x)")
    ax.grid(True, which="major", alpha=0.3)
    seeds = len({r["seed"] for r in final})
    ax.legend(
        title=f"one point per run:\nits last gain, {seeds} seed{'s' if seeds != 1 else ''}",
        loc="center left",
        bbox_to_anchor=(1.02, 0.5),
        frameon=False,
    )
    ax.set_title("LQR-v0: final gain against k1")
    return plotting._save(fig, path)


def _plot_all(rows: Sequence[dict[str, Any]], out: str | os.PathLike[str]) -> list[Path]:
    """The figures of a deep table: ``deep_{env}.png`` per env, ``deep_lqr_gain.png``."""
    import matplotlib.pyplot as plt

    out = Path(out)
    written = []
    envs = sorted({r["env"] for r in rows})
    for env in envs:
        plt.close(plot_curves(rows, env, out / f"deep_{env}.png"))
        written.append(out / f"deep_{env}.png")
    if "lqr" in envs:
        plt.close(plot_final(rows, out / "deep_lqr_gain.png"))
        written.append(out / "deep_lqr_gain.png")
    return written


# -- report -----------------------------------------------------------------------------


def _range(values: Sequence[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return format(lo, fmt) if lo == hi else f"{format(lo, fmt)} to {format(hi, fmt)}"


def report(rows: Sequence[dict[str, Any]], seconds: float | None = None, notes: str = "") -> str:
    """The markdown section: final results per algorithm and dt, and what they show."""
    final = _final(rows)
    lines = ["## Deep RL across time steps: DAU, DDPG and SAC", ""]
    seeds = sorted({r["seed"] for r in final})
    lines.append(
        f"Seeds {', '.join(map(str, seeds))}; every run the same physical time of "
        f"experience at every dt and {UPDATES_PER_SECOND:g} gradient steps per second, "
        f"networks {NET_ARCH}, batch {BATCH_SIZE}."
        + (f" Wall time {seconds:.0f} s." if seconds is not None else "")
        + (f" {notes}" if notes else "")
    )
    lqr = [r for r in final if r["env"] == "lqr"]
    if lqr:
        budget = lqr[0]["budget"]
        lines += [
            "",
            f"LQR-v0 (gamma = {GAMMA['lqr']}), {budget:g} s of experience per run; the final "
            "gain (range over seeds) against k1, and the final return over V* (1 = optimal):",
            "",
            "| dt | k1 | "
            + " | ".join(f"{LABELS[a]} gain" for a in ALGORITHMS)
            + " | "
            + " | ".join(f"{LABELS[a]} return/V*" for a in ALGORITHMS)
            + " |",
            "|---:|---:|" + "---:|" * (2 * len(ALGORITHMS)),
        ]
        for dt in sorted({r["dt"] for r in lqr}, reverse=True):
            at = [r for r in lqr if r["dt"] == dt]
            cells = [f"{dt:g}", f"{at[0]['k1']:.3f}"]
            for key, fmt in (("gain", ".3f"), ("return_ratio", ".3f")):
                for a in ALGORITHMS:
                    v = [r[key] for r in at if r["algorithm"] == a]
                    cells.append(_range(v, fmt) if v else "")
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", _lqr_summary(lqr)]
    pend = [r for r in final if r["env"] == "pendulum"]
    if pend:
        budget = pend[0]["budget"]
        lines += [
            "",
            f"Pendulum-v1 re-timed by `TimeStep` (gamma = {GAMMA['pendulum']} per second), "
            f"{budget:g} s of experience per run; final return over a 10 s episode:",
            "",
            "| dt | " + " | ".join(LABELS[a] for a in ALGORITHMS) + " |",
            "|---:|" + "---:|" * len(ALGORITHMS),
        ]
        for dt in sorted({r["dt"] for r in pend}, reverse=True):
            at = [r for r in pend if r["dt"] == dt]
            cells = [f"{dt:g}"]
            for a in ALGORITHMS:
                v = [r["return"] for r in at if r["algorithm"] == a]
                cells.append(_range(v, ".0f") if v else "")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _lqr_summary(lqr: Sequence[dict[str, Any]]) -> str:
    """One sentence per algorithm: the worst relative gain error over dt and seeds, and
    the spread of the final return ratio."""
    parts = []
    for a in ALGORITHMS:
        at = [r for r in lqr if r["algorithm"] == a]
        if not at:
            continue
        errs = {
            dt: max(abs(r["gain"] - r["k1"]) / r["k1"] for r in at if r["dt"] == dt)
            for dt in sorted({r["dt"] for r in at})
        }
        ok = [dt for dt, e in errs.items() if e <= 0.1]
        worst = max(errs.values())
        parts.append(
            f"{LABELS[a]}: gain within 10% of k1 in every seed at "
            + (", ".join(f"{d:g}" for d in sorted(ok, reverse=True)) if ok else "no dt")
            + f" (worst error {worst:.0%}); return/V* "
            + _range([r["return_ratio"] for r in at], ".2f")
            + "."
        )
    return " ".join(parts)


def run_preset(
    preset: str = "default",
    out: str | os.PathLike[str] = "results-deep",
    executor: Executor | None = None,
    jobs: int | None = None,
    seed: int = 0,
    progress: Callable[[list[dict[str, Any]]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs a preset and writes :data:`OUTPUTS` (``deep_pendulum.png`` only for a preset
    with Pendulum) into ``out``: checked writable before any computing, and the old files
    replaced only once all new ones are written."""
    specs = runs(preset, seed)
    check_jobs(jobs)
    if executor is None:
        _require_sb3()
    with _results.staged(out, OUTPUTS, "deep") as staging:
        start = time.perf_counter()
        rows = sweep(specs, executor, jobs, progress)
        seconds = time.perf_counter() - start
        write_csv(rows, staging / "deep.csv")
        _plot_all(rows, staging)
        (staging / "deep.md").write_text(report(rows, seconds, notes=f"Preset {preset!r}."))
    return rows
