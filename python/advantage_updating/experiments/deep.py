"""The dt-sweep of deep RL algorithms: DAU against stable-baselines3's DDPG and SAC (and
DQN on CartPole-v1's discrete actions), under a protocol that gives each the same chance.

The hypothesis (Tallec, Blier and Ollivier 2019, after Baird 1994): with every rate stated
per second of physical time, deep advantage updating learns alike at every time step dt,
while Q-function methods (DDPG, SAC, DQN) degrade as dt shrinks, since their Q(s, a) keeps
only an O(dt) trace of the action.

**The protocol.** Every run gets the same budget of *physical* time (seconds of
experience) at every dt, long enough that every algorithm learns the LQR at dt = 0.1 (180 s:
SAC needed ~180 s there); every algorithm the same number of gradient steps per second
(:data:`UPDATES_PER_SECOND`: the same ``train_freq`` and ``gradient_steps``), the same
networks (:data:`NET_ARCH`) and batch size, a discount of gamma per second (gamma**dt per
step), one second of experience before learning, and learning rates per second of physical
time (each gradient step's rate is the rate per second times the seconds per update).
DDPG explores with the same Ornstein-Uhlenbeck process in physical time as DAU (independent
noise per step would explore less at small dt; SB3's DDPG has no noise by default). Two
protocols, each run and reported on its own:

- ``"tuned"``: the same tuning effort for every algorithm, DAU included. At the largest dt
  of each environment, every point of a small grid (:data:`LR_GRID`, learning rates per
  second, the critic's; each algorithm keeps its own actor-to-critic ratio, DAU's a
  fifth, SB3's one; for SAC also :data:`ENT_GRID`, its entropy
  coefficient per second, ent_coef = c * dt per step) is run over ``tune_seeds`` seeds of
  their own (those after the reported seeds: the choice is not made on them); the point with the
  best median final score is then held fixed at every dt. All networks use ELU
  activations (DAU's default) so that the networks are the same.
- ``"defaults"``: every algorithm at its package's defaults (DAU's ``learning_rate`` 0.1 per
  second and an actor at a fifth of it; SB3's DDPG 1e-3 and SAC 3e-4 per gradient step with
  SAC's automatic entropy coefficient; SB3's DQN 1e-4, its epsilon-greedy exploration and a
  target network copied every second), each with its own activations.

DAU's ``variant`` selects its options against actor saturation (:data:`VARIANTS`).

- ``LQR-v0`` (Baird's LQR, gamma = 0.9): every ``budget / evals`` seconds the deterministic
  policy is measured: its gain (least-squares u = -k x on [-0.5, 0.5]) against k1, and its
  discounted return from x0 in {-0.8, -0.4, 0.3, 0.6} over ``EVAL_TIME`` seconds, with the
  exact dynamics, divided by V*(x0) (1 is optimal; costs are negative, so larger is worse).
  A run *fails* (:func:`failed`) when its final return is more than :data:`FAIL_RETURN`
  times V* or its final gain is off k1 by more than :data:`FAIL_GAIN` of k1.
- ``Pendulum-v1`` and ``CartPole-v1`` (discrete actions: DAU against DQN) re-timed by
  :class:`~advantage_updating.wrappers.TimeStep`: the return of the deterministic policy over
  one episode (reward per second kept), mean over five fixed initial states.

Runs go to any :class:`concurrent.futures.Executor` (by default a process pool over the
local cores; a ``dask.distributed`` client's executor works too); each run uses one torch
thread (:data:`TORCH_THREADS`), measured fastest on two shared cores. A preset with the
tuned protocol runs in two stages (the grid and the defaults' runs, then the tuned runs).
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from advantage_updating.experiments import _results
from advantage_updating.experiments._pool import _local_pool, check_jobs

__all__ = [
    "OUTPUTS",
    "PRESETS",
    "VARIANTS",
    "Run",
    "choose",
    "count",
    "failed",
    "plot_curves",
    "plot_final",
    "read_csv",
    "report",
    "run",
    "run_preset",
    "runs",
    "seed_span",
    "sweep",
    "tuned_runs",
    "write_csv",
]

ALGORITHMS = ("dau", "ddpg", "sac", "dqn")
#: The algorithms of each environment: DQN for CartPole-v1's discrete actions, which DDPG
#: and SAC do not take.
ENV_ALGORITHMS = {
    "lqr": ("dau", "ddpg", "sac"),
    "pendulum": ("dau", "ddpg", "sac"),
    "cartpole": ("dau", "dqn"),
}
ENVS = tuple(ENV_ALGORITHMS)
PROTOCOLS = ("tuned", "defaults")
#: The files a run writes into its folder; only these are ever replaced or removed there.
OUTPUTS = (
    "deep.csv",
    "deep_lqr.png",
    "deep_lqr_gain.png",
    "deep_pendulum.png",
    "deep_cartpole.png",
    "deep.md",
)
LABELS = {"dau": "DAU", "ddpg": "DDPG", "sac": "SAC", "dqn": "DQN"}
ENV_LABELS = {
    "lqr": "LQR-v0",
    "pendulum": "Pendulum-v1 (TimeStep)",
    "cartpole": "CartPole-v1 (TimeStep)",
}
#: Discount per second (Pendulum: the authors' 0.8; CartPole: 0.99 per 0.02 s step ~ 0.6).
GAMMA = {"lqr": 0.9, "pendulum": 0.8, "cartpole": 0.6}
UPDATES_PER_SECOND = 50.0
NET_ARCH = [64, 64]
BATCH_SIZE = 64
EVAL_TIME = 6.0  # seconds of an LQR evaluation episode (x has fallen below 1% of x0)
LQR_X0 = (-0.8, -0.4, 0.3, 0.6)
LQR_EPISODE_TIME = 3.0
EPISODE_EVAL_SEEDS = (0, 1, 2, 3, 4)
PENDULUM_EVAL_SEEDS = EPISODE_EVAL_SEEDS
TORCH_THREADS = 1
#: The tuned protocol's grid: learning rates per second of physical time (at 50 updates per
#: second, 3e-4 to 1e-2 per gradient step: SB3's SAC and DDPG defaults, 3e-4 and 1e-3, are
#: in it, DAU's 0.1 per second between two points).
LR_GRID = (0.015, 0.05, 0.15, 0.5)
#: SAC's entropy coefficients per second in the tuned protocol (ent_coef = c * dt per step,
#: against LQR rewards of about -0.3 dt per step).
ENT_GRID = (0.01, 0.1)
#: A run fails when its final return is more than FAIL_RETURN times V*, or its final gain
#: is off k1 by more than FAIL_GAIN times k1 (LQR-v0).
FAIL_RETURN = 2.0
FAIL_GAIN = 0.5
#: DAU's options against actor saturation: the keyword arguments of each variant.
VARIANTS: dict[str, dict[str, Any]] = {
    "plain": {},
    "penalty": {"actor_penalty": 0.01},
    "layernorm": {"policy_kwargs": {"layer_norm": True, "last_layer": "zero_bias"}},
    "zero_last": {"policy_kwargs": {"last_layer": "zero"}},
}

#: name -> environments and their dt, seeds, physical-time budget per env (s), evals,
#: protocols, DAU's variants, the grid and its seeds (tuned protocol).
PRESETS: dict[str, dict[str, Any]] = {
    # The plumbing in seconds, for the tests: both protocols, the grid, two DAU variants.
    "tiny": {
        "dts": {"lqr": (0.1, 0.03)},
        "seeds": 1,
        "budget": {"lqr": 2.0},
        "evals": 2,
        "protocols": ("tuned", "defaults"),
        "variants": ("plain", "penalty"),
        "grid": {"learning_rate": (0.05, 0.15), "ent_coef": (0.1,)},
        "tune_seeds": 1,
    },
    "quick": {
        "dts": {"lqr": (0.1, 0.03)},
        "seeds": 1,
        "budget": {"lqr": 2.0},
        "evals": 2,
        "protocols": ("defaults",),
    },
    "default": {
        "dts": {"lqr": (0.1, 0.03, 0.01, 0.003)},
        "seeds": 3,
        "budget": {"lqr": 180.0},
        "evals": 9,
        "protocols": ("tuned", "defaults"),
        "grid": {"learning_rate": LR_GRID, "ent_coef": ENT_GRID},
        "tune_seeds": 2,
    },
    # The authors' benchmarks (the LQR is the default preset's): dt spanning 20x (they use
    # 5e-4 to 5e-2). Estimated from measured CPU seconds per physical second: ~1.3 h on two
    # dedicated cores (150 s runs would fit in 60 minutes, but are short for Pendulum-v1).
    "full": {
        "dts": {"pendulum": (0.05, 0.01, 0.0025), "cartpole": (0.02, 0.005, 0.001)},
        "seeds": 3,
        "budget": {"pendulum": 300.0, "cartpole": 300.0},
        "evals": 6,
        "protocols": ("tuned", "defaults"),
        "grid": {"learning_rate": LR_GRID, "ent_coef": ENT_GRID},
        "tune_seeds": 1,
    },
    # DAU's failure rate per variant: 20 seeds per dt, at its package defaults.
    "failures": {
        "dts": {"lqr": (0.1, 0.03, 0.01, 0.003)},
        "seeds": 20,
        "budget": {"lqr": 60.0},
        "evals": 3,
        "protocols": ("defaults",),
        "algorithms": ("dau",),
        "variants": tuple(VARIANTS),
    },
    "failures-tiny": {
        "dts": {"lqr": (0.1, 0.03)},
        "seeds": 2,
        "budget": {"lqr": 2.0},
        "evals": 1,
        "protocols": ("defaults",),
        "algorithms": ("dau",),
        "variants": tuple(VARIANTS),
    },
}


@dataclass(frozen=True)
class Run:
    """One training run: ``algorithm`` on ``env`` at time step ``dt`` for ``budget``
    seconds of physical time, measured ``evals`` times along the way, under ``protocol``
    (``"tuned"`` or ``"defaults"``); ``learning_rate`` per second (None: the package's
    default), SAC's ``ent_coef`` per second (None: SB3's automatic one), DAU's ``variant``
    (:data:`VARIANTS`), and ``stage`` (``"tune"``: a grid point, ``"eval"``: reported)."""

    env: str
    algorithm: str
    dt: float
    seed: int
    budget: float
    evals: int
    protocol: str = "defaults"
    learning_rate: float | None = None
    ent_coef: float | None = None
    variant: str = "plain"
    stage: str = "eval"


def _check_preset(preset: str) -> dict[str, Any]:
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    return PRESETS[preset]


def _configs(p: dict[str, Any], env: str) -> list[tuple[str, str]]:
    """(algorithm, variant) of a preset on one env: DAU in each variant, the others once."""
    algos = [a for a in ENV_ALGORITHMS[env] if a in p.get("algorithms", ALGORITHMS)]
    return [
        (a, v) for a in algos for v in (p.get("variants", ("plain",)) if a == "dau" else ("plain",))
    ]


def _grid_points(p: dict[str, Any], algo: str) -> list[tuple[float, float | None]]:
    grid = p.get("grid", {})
    ents = grid.get("ent_coef", ()) if algo == "sac" else (None,)
    return [(lr, ent) for lr in grid.get("learning_rate", ()) for ent in ents]


def runs(preset: str = "default", seed: int = 0) -> list[Run]:
    """The runs of a preset's first stage: the tuning grid at each env's largest dt (the
    seeds after the reported ones: ``seed + seeds``...) and every run of the defaults
    protocol (seeds ``seed``, ``seed + 1``...). The tuned protocol's runs follow from the
    grid (:func:`tuned_runs`), on the reported seeds."""
    p = _check_preset(preset)
    out: list[Run] = []
    for env, dts in p["dts"].items():
        for algo, variant in _configs(p, env):
            if "tuned" in p["protocols"]:
                for lr, ent in _grid_points(p, algo):
                    out += [
                        Run(
                            env,
                            algo,
                            max(dts),
                            seed + p["seeds"] + s,
                            p["budget"][env],
                            p["evals"],
                            "tuned",
                            lr,
                            ent,
                            variant,
                            "tune",
                        )
                        for s in range(p["tune_seeds"])
                    ]
            if "defaults" in p["protocols"]:
                out += [
                    Run(env, algo, dt, seed + s, p["budget"][env], p["evals"], variant=variant)
                    for dt in dts
                    for s in range(p["seeds"])
                ]
    return out


def seed_span(preset: str = "default") -> int:
    """How many consecutive seeds from ``seed`` a preset uses (the reported ones, then the
    tuning grid's)."""
    p = _check_preset(preset)
    return p["seeds"] + (p.get("tune_seeds", 0) if "tuned" in p["protocols"] else 0)


def count(preset: str = "default") -> int:
    """The number of runs of a preset, both stages."""
    p = _check_preset(preset)
    tuned = 0
    if "tuned" in p["protocols"]:
        tuned = sum(len(dts) * len(_configs(p, env)) * p["seeds"] for env, dts in p["dts"].items())
    return len(runs(preset)) + tuned


def _score(row: dict[str, Any]) -> float:
    """Larger is better: minus the LQR's return ratio, or the episode's return; a run whose
    measurement is not finite (a diverged network) scores worst."""
    score = -row["return_ratio"] if row["env"] == "lqr" else row["return"]
    return float(score) if math.isfinite(score) else -math.inf


def choose(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], tuple[float, Any]]:
    """(env, algorithm, variant) -> the grid point (learning_rate, ent_coef) whose median
    final score over its tuning seeds is best (ties: the first in grid order)."""
    final = [r for r in _final(rows) if r.get("stage") == "tune"]
    scores: dict[tuple[str, str, str], dict[tuple[float, Any], list[float]]] = {}
    for r in final:
        key = (r["env"], r["algorithm"], r.get("variant") or "plain")
        scores.setdefault(key, {}).setdefault((r["learning_rate"], r["ent_coef"]), []).append(
            _score(r)
        )
    return {
        k: max(points, key=lambda pt: float(np.median(points[pt]))) for k, points in scores.items()
    }


def tuned_runs(
    preset: str, chosen: dict[tuple[str, str, str], tuple[float, Any]], seed: int = 0
) -> list[Run]:
    """The tuned protocol's runs: every dt and seed, with the grid point ``chosen`` for each
    (env, algorithm, variant)."""
    p = _check_preset(preset)
    if "tuned" not in p["protocols"]:
        return []
    out = []
    for env, dts in p["dts"].items():
        for algo, variant in _configs(p, env):
            lr, ent = chosen[(env, algo, variant)]
            out += [
                Run(
                    env, algo, dt, seed + s, p["budget"][env], p["evals"], "tuned", lr, ent, variant
                )
                for dt in dts
                for s in range(p["seeds"])
            ]
    return out


# -- one run ----------------------------------------------------------------------------


def _make_env(run: Run) -> Any:
    if run.env == "lqr":
        from advantage_updating import LQREnv

        return LQREnv(dt=run.dt, gamma=GAMMA["lqr"], episode_time=LQR_EPISODE_TIME)
    if run.env in ("pendulum", "cartpole"):
        import gymnasium

        from advantage_updating.envs.wrappers import TimeStep

        if run.env == "pendulum":
            return TimeStep(gymnasium.make("Pendulum-v1"), dt=run.dt)
        return TimeStep(gymnasium.make("CartPole-v1"), dt=run.dt, attr="tau")
    raise ValueError(f"env must be one of {ENVS}, got {run.env!r}")


def _make_model(run: Run, env: Any) -> Any:
    import torch
    from stable_baselines3 import DDPG, DQN, SAC

    from advantage_updating.dau import DAU, OrnsteinUhlenbeckNoise, update_schedule

    if run.protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {run.protocol!r}")
    if run.variant not in VARIANTS or (run.algorithm != "dau" and run.variant != "plain"):
        raise ValueError(
            f"variant must be one of {sorted(VARIANTS)} for DAU, 'plain' for the others, got "
            f"{run.variant!r} for {run.algorithm!r}"
        )
    gamma = GAMMA[run.env]
    # The same network for every algorithm in the tuned protocol: DAU's ELU activations.
    net: dict[str, Any] = {"net_arch": NET_ARCH}
    if run.protocol == "tuned":
        net["activation_fn"] = torch.nn.ELU
    if run.algorithm == "dau":
        options = dict(VARIANTS[run.variant])
        # The grid sets the critic's rate; the actor keeps DAU's ratio (a fifth), as the SB3
        # algorithms keep theirs (one rate for both).
        rates: dict[str, Any] = (
            {} if run.learning_rate is None else {"learning_rate": run.learning_rate}
        )
        return DAU(
            "MlpPolicy",
            env,
            dt=run.dt,
            gamma=gamma,
            updates_per_second=UPDATES_PER_SECOND,
            batch_size=BATCH_SIZE,
            policy_kwargs={**net, **options.pop("policy_kwargs", {})},
            seed=run.seed,
            **rates,
            **options,
        )
    # The same updates per second as DAU's, and one second before learning.
    train_freq, gradient_steps = update_schedule(run.dt, UPDATES_PER_SECOND)
    seconds_per_update = run.dt * train_freq / gradient_steps
    common: dict[str, Any] = dict(
        gamma=gamma**run.dt,
        train_freq=train_freq,
        gradient_steps=gradient_steps,
        learning_starts=math.ceil(1.0 / run.dt),
        batch_size=BATCH_SIZE,
        policy_kwargs=net,
        seed=run.seed,
    )
    if run.learning_rate is not None:
        common["learning_rate"] = run.learning_rate * seconds_per_update
    if run.algorithm == "ddpg":
        dim = int(np.prod(env.action_space.shape))
        noise = OrnsteinUhlenbeckNoise(dim, run.dt, std=0.3, time=0.3)
        return DDPG("MlpPolicy", env, action_noise=noise, **common)
    if run.algorithm == "sac":
        ent = "auto" if run.ent_coef is None else run.ent_coef * run.dt
        return SAC("MlpPolicy", env, ent_coef=ent, **common)
    if run.algorithm == "dqn":
        # Its target network copied every second of physical time (SB3 counts steps).
        return DQN("MlpPolicy", env, target_update_interval=math.ceil(1.0 / run.dt), **common)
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


def _episode_measure(model: Any, run: Run) -> dict[str, float]:
    """The deterministic policy's return over one episode (of the re-timed env), mean over
    :data:`EPISODE_EVAL_SEEDS`."""
    envs = [_make_env(run) for _ in EPISODE_EVAL_SEEDS]
    obs = np.stack([e.reset(seed=s)[0] for e, s in zip(envs, EPISODE_EVAL_SEEDS, strict=True)])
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
    measure: Callable[[Any], dict[str, float]] = (
        partial(_lqr_measure, dt=spec.dt)
        if spec.env == "lqr"
        else partial(_episode_measure, run=spec)
    )
    rows: list[dict[str, Any]] = []

    class Measure(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps in marks:
                row = {**asdict(spec), "steps": self.num_timesteps}
                row["time"] = round(self.num_timesteps * spec.dt, 6)
                row.update(measure(self.model))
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
    "protocol",
    "learning_rate",
    "ent_coef",
    "variant",
    "stage",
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
                elif k in ("env", "algorithm", "protocol", "variant", "stage"):
                    row[k] = v
                else:
                    row[k] = float(v)
            rows.append(row)
    return rows


# -- plots ------------------------------------------------------------------------------


def _metric(env: str) -> tuple[str, str]:
    if env == "lqr":
        return "return_ratio", "return / V*(x0)  (1 = optimal)"
    return "return", "return over an episode"


def _reported(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of the reported runs (not the tuning grid's)."""
    return [r for r in rows if (r.get("stage") or "eval") == "eval"]


Config = tuple[str, str, str]  # (protocol, algorithm, variant)


def _config(row: dict[str, Any]) -> Config:
    return (row.get("protocol") or "defaults", row["algorithm"], row.get("variant") or "plain")


def _configs_of(rows: Sequence[dict[str, Any]]) -> list[Config]:
    """The configurations present, in the order of PROTOCOLS, ALGORITHMS and VARIANTS."""
    order = {
        c: (PROTOCOLS.index(c[0]), ALGORITHMS.index(c[1]), list(VARIANTS).index(c[2]))
        for c in {_config(r) for r in rows}
    }
    return sorted(order, key=order.__getitem__)


def _by_dt_and_config(
    rows: Sequence[dict[str, Any]],
) -> Iterator[tuple[float, Config, list[dict[str, Any]]]]:
    """(dt, configuration, its rows) for every dt, largest first, and every configuration
    run there, in :func:`_configs_of`'s order."""
    for dt in sorted({r["dt"] for r in rows}, reverse=True):
        for config in _configs_of(rows):
            at = [r for r in rows if r["dt"] == dt and _config(r) == config]
            if at:
                yield dt, config, at


def _label(config: Config, protocols: int = 1) -> str:
    protocol, algo, variant = config
    text = LABELS[algo] + ("" if variant == "plain" else f" {variant}")
    return text + (f" ({protocol})" if protocols > 1 else "")


def _curves(
    rows: Sequence[dict[str, Any]], env: str, config: Config, key: str
) -> dict[float, tuple[list[float], list[float], list[float], list[float], int]]:
    """dt -> (times, mean over seeds, min, max, number of seeds)."""
    by: dict[float, dict[float, list[float]]] = {}
    for r in rows:
        if r["env"] == env and _config(r) == config and r.get(key) is not None:
            by.setdefault(r["dt"], {}).setdefault(r["time"], []).append(r[key])
    out = {}
    for dt, ts in sorted(by.items()):
        t = sorted(ts)
        out[dt] = (
            t,
            [float(np.mean(ts[x])) for x in t],
            [float(min(ts[x])) for x in t],
            [float(max(ts[x])) for x in t],
            max(len(v) for v in ts.values()),
        )
    return out


def plot_curves(
    rows: Sequence[dict[str, Any]], env: str = "lqr", path: str | os.PathLike[str] | None = None
) -> Any:
    """Learning curves against physical time, one panel per algorithm (and protocol and DAU
    variant; two columns, shared axes), dt as colour: the mean over seeds as the line, the
    range over them (min to max) as the band. The tuning grid's runs are not drawn."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from advantage_updating import plotting

    plt = plotting._pyplot()
    rows = [r for r in _reported(rows) if r["env"] == env]
    key, label = _metric(env)
    configs = _configs_of(rows)
    protocols = len({c[0] for c in configs})
    dts = sorted({r["dt"] for r in rows})
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(dts), 1)))
    fig, axes, strips, spare = plotting._grid(max(len(configs), 1), strip=0, row=2.7)
    seeds = 1
    for ax, config in zip(axes, configs, strict=False):
        for dt, (t, mean, lo, hi, n) in _curves(rows, env, config, key).items():
            colour = colours[dts.index(dt)]
            ax.plot(t, mean, marker="o", ms=3, color=colour)
            if n > 1:
                ax.fill_between(t, lo, hi, color=colour, alpha=0.15, linewidth=0)
            seeds = max(seeds, n)
        ax.set_title(_label(config, protocols))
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
        text = f"line: mean of {seeds} seeds; band: min to max"
        handles.append(Patch(color="0.5", alpha=0.3, lw=0, label=text))
    else:
        handles.append(Line2D([], [], color="none", label="one seed: no spread to show"))
    if env == "lqr":
        handles.append(Line2D([], [], color="k", lw=0.8, ls=":", label="optimal (V*)"))
    if spare is not None:
        spare.legend(handles=handles, loc="center", frameon=False)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncols=3, frameon=False)
    fig.suptitle(f"{ENV_LABELS.get(env, env)}: learning per second")
    return plotting._save(fig, path)


def _final(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The last measurement of each run."""
    last: dict[tuple[Any, ...], dict[str, Any]] = {}
    for r in rows:
        k = (
            r["env"],
            r["dt"],
            r["seed"],
            *_config(r),
            r.get("stage") or "eval",
            r.get("learning_rate"),
            r.get("ent_coef"),
        )
        if k not in last or r["steps"] > last[k]["steps"]:
            last[k] = r
    return list(last.values())


def failed(row: dict[str, Any]) -> bool:
    """A final LQR measurement that failed: return over V* above :data:`FAIL_RETURN`, or the
    gain off k1 by more than :data:`FAIL_GAIN` times k1."""
    return bool(
        row["return_ratio"] > FAIL_RETURN or abs(row["gain"] - row["k1"]) > FAIL_GAIN * row["k1"]
    )


def plot_final(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None) -> Any:
    """LQR: the final gain of every reported run (one point per seed) against dt, with
    k1."""
    from advantage_updating import plotting

    final = [r for r in _final(_reported(rows)) if r["env"] == "lqr"]
    fig, (ax,), _, _ = plotting._grid(1, strip=0, row=3.0)
    markers = {"dau": "o", "ddpg": "s", "sac": "^", "dqn": "v"}
    configs = _configs_of(final)
    protocols = len({c[0] for c in configs})
    for i, config in enumerate(configs):
        pts = [r for r in final if _config(r) == config]
        shift = 1.0 + 0.05 * (i - (len(configs) - 1) / 2)  # side by side on the log axis
        ax.scatter(
            [r["dt"] * shift for r in pts],
            [r["gain"] for r in pts],
            label=_label(config, protocols),
            s=22,
            marker=markers.get(config[1], "o"),
            facecolors="none" if config[0] == "defaults" and protocols > 1 else None,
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
    envs = sorted({r["env"] for r in _reported(rows)})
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


def _stat(values: Sequence[float], fmt: str, centre: Callable[[Any], Any] = np.mean) -> str:
    if len(values) == 1:
        return format(values[0], fmt)
    return f"{format(float(centre(values)), fmt)} ({_range(values, fmt)})"


def protocol_text(preset: str | None = None) -> str:
    """The protocol, in words, with its numbers (the report's first paragraph)."""
    p = PRESETS.get(preset or "", {})
    grid = p.get("grid", {})
    lrs = ", ".join(f"{x:g}" for x in grid.get("learning_rate", LR_GRID))
    ents = ", ".join(f"{x:g}" for x in grid.get("ent_coef", ENT_GRID))
    return (
        f"Every run: the same seconds of experience at every dt, {UPDATES_PER_SECOND:g} "
        f"gradient steps per second of physical time for every algorithm, networks "
        f"{NET_ARCH}, batch {BATCH_SIZE}, the discount per second of each env "
        f"({', '.join(f'{ENV_LABELS[e]} {g:g}' for e, g in GAMMA.items())}; gamma**dt per "
        "step), one second before learning, learning rates per second (each step's rate is "
        "that times the seconds per update); DDPG explores with DAU's Ornstein-Uhlenbeck "
        "noise in physical time. *tuned*: at each env's largest dt, a grid of learning "
        f"rates per second ({lrs}; the critic's, each algorithm keeping its own actor "
        "ratio: DAU's 1/5, SB3's 1) and, for SAC, of entropy "
        f"coefficients per second ({ents}; ent_coef = c dt per step) is run over seeds of "
        "its own (the seeds after the reported ones); the point with the best median "
        "final score (LQR: return/V*; episodes: return) is held fixed at every dt, for "
        "every algorithm, DAU included, all with ELU activations. *defaults*: every "
        "algorithm at its package's defaults (DAU: 0.1 per second, actor 1/5; DDPG 1e-3 "
        "and SAC 3e-4 per gradient step, SAC's automatic entropy; DQN 1e-4, "
        "epsilon-greedy, target copied every second), each with its own activations. "
        f"A run **fails** (LQR-v0) when its final return is more than {FAIL_RETURN:g} "
        f"times V* or its final gain is off k1 by more than {FAIL_GAIN:.0%} of k1."
    )


def report(
    rows: Sequence[dict[str, Any]],
    seconds: float | None = None,
    notes: str = "",
    preset: str | None = None,
) -> str:
    """The markdown section: the protocol, the tuning's choices, final results per
    algorithm and dt with the failed seeds, and a summary per configuration."""
    final = _final(rows)
    shown = _reported(final)
    lines = ["## Deep RL across time steps: DAU, DDPG and SAC", "", protocol_text(preset), ""]
    seeds = sorted({r["seed"] for r in shown})
    lines.append(
        f"Reported seeds {', '.join(map(str, seeds))}."
        + (f" Wall time {seconds:.0f} s." if seconds is not None else "")
        + (f" {notes}" if notes else "")
    )
    tune = [r for r in final if r.get("stage") == "tune"]
    if tune:
        chosen = choose(rows)
        lines += [
            "",
            "### The tuned protocol's grid",
            "",
            "At each env's largest dt; median final score over the tuning seeds (LQR: "
            "return/V*, smaller is better; episodes: return, larger is better), the chosen "
            "point in bold:",
            "",
            "| env | dt | algorithm | learning rate (1/s) | SAC entropy (1/s) | score | seeds |",
            "|---|---:|---|---:|---:|---:|---:|",
        ]
        points: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
        for r in tune:
            k = (
                r["env"],
                r["algorithm"],
                r.get("variant") or "plain",
                r["learning_rate"],
                r["ent_coef"],
            )
            points.setdefault(k, []).append(r)
        for (env, algo, variant, lr, ent), rs in points.items():
            metric = "return_ratio" if env == "lqr" else "return"
            score = float(np.median([r[metric] for r in rs]))
            bold = chosen.get((env, algo, variant)) == (lr, ent)
            cell = f"**{score:.3g}**" if bold else f"{score:.3g}"
            name = LABELS[algo] + ("" if variant == "plain" else f" {variant}")
            lines.append(
                f"| {ENV_LABELS[env]} | {rs[0]['dt']:g} | {name} | {lr:g} | "
                f"{'' if ent is None else format(ent, 'g')} | {cell} | {len(rs)} |"
            )
    for protocol in PROTOCOLS:
        at_p = [r for r in shown if (r.get("protocol") or "defaults") == protocol]
        if not at_p:
            continue
        lines += ["", f"### Protocol: {protocol}"]
        lqr = [r for r in at_p if r["env"] == "lqr"]
        if lqr:
            lines += [
                "",
                f"LQR-v0, {lqr[0]['budget']:g} s of experience per run: final gain (mean, "
                "range over seeds) against k1, final return over V* (median, range; 1 = "
                "optimal) and the failed seeds:",
                "",
                "| dt | k1 | algorithm | gain | return/V* | failed |",
                "|---:|---:|---|---:|---:|---:|",
            ]
            for dt, config, at in _by_dt_and_config(lqr):
                lines.append(
                    f"| {dt:g} | {at[0]['k1']:.3f} | {_label(config)} | "
                    f"{_stat([r['gain'] for r in at], '.3f')} | "
                    f"{_stat([r['return_ratio'] for r in at], '.3f', np.median)} | "
                    f"{sum(map(failed, at))}/{len(at)} |"
                )
            lines += ["", _lqr_summary(lqr)]
        for env in ("pendulum", "cartpole"):
            ep = [r for r in at_p if r["env"] == env]
            if not ep:
                continue
            lines += [
                "",
                f"{ENV_LABELS[env]} (gamma = {GAMMA[env]} per second), {ep[0]['budget']:g} s "
                "of experience per run; final return over an episode (mean, range over "
                "seeds):",
                "",
                "| dt | algorithm | return |",
                "|---:|---|---:|",
            ]
            for dt, config, at in _by_dt_and_config(ep):
                lines.append(
                    f"| {dt:g} | {_label(config)} | {_stat([r['return'] for r in at], '.1f')} |"
                )
    return "\n".join(lines) + "\n"


def _lqr_summary(lqr: Sequence[dict[str, Any]]) -> str:
    """One sentence per configuration: the failed seeds, the dt at which every seed ends
    within 10% of k1, the worst relative gain error."""
    parts = []
    for config in _configs_of(lqr):
        at = [r for r in lqr if _config(r) == config]
        errs = {
            dt: max(abs(r["gain"] - r["k1"]) / r["k1"] for r in at if r["dt"] == dt)
            for dt in sorted({r["dt"] for r in at})
        }
        ok = [dt for dt, e in errs.items() if e <= 0.1]
        parts.append(
            f"{_label(config)}: {sum(map(failed, at))} of {len(at)} runs failed; gain within "
            "10% of k1 in every seed at "
            + (", ".join(f"{d:g}" for d in sorted(ok, reverse=True)) if ok else "no dt")
            + f" (worst error {max(errs.values()):.0%})."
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
    """Runs a preset and writes :data:`OUTPUTS` (``deep_{env}.png`` for the envs it has)
    into ``out``: checked writable before any computing, and the old files replaced only
    once all new ones are written. A preset with the tuned protocol runs in two stages on
    the same executor: the grid and the defaults' runs, then the tuned runs with the grid's
    choices (:func:`choose`)."""
    specs = runs(preset, seed)
    check_jobs(jobs)
    if executor is None:
        _require_sb3()
    with _results.staged(out, OUTPUTS, "deep") as staging:
        start = time.perf_counter()
        rows = sweep(specs, executor, jobs, progress)
        rows += sweep(tuned_runs(preset, choose(rows), seed), executor, jobs, progress)
        seconds = time.perf_counter() - start
        write_csv(rows, staging / "deep.csv")
        _plot_all(rows, staging)
        (staging / "deep.md").write_text(
            report(rows, seconds, notes=f"Preset {preset!r}.", preset=preset)
        )
    return rows
