"""Speed of the environments, as ratios against baselines run side by side in one process.

1. ``LQRVectorEnv`` (one Rust call per batch step) against gymnasium's ``SyncVectorEnv``
   over ``LQREnv`` (one Python call per sub-environment), at 1, 64 and 4096 environments,
   in env-steps per second. Targets: >= 50x at 64 environments, >= 500x at 4096. These
   rows use LQRVectorEnv's default, one thread, like the baseline. A last table times the
   opt-in ``num_threads=--threads`` against one thread at 262,144 environments.
2. One ``LQREnv.step`` against ``PythonLQREnv`` below, a plain-Python gymnasium env doing
   the same arithmetic (clip, x' = x + dt u, the reward of eq. 18, a noise draw, the two
   flags, a float32 observation). Target: ratio >= 1 (our step costs no more).

Each measurement is the best of ``--repeats`` timed blocks, alternating between the two
sides, so that both see the same load on a shared machine.

    .venv/bin/python benches/bench_vector_env.py [--repeats 5] [--quick]
"""

from __future__ import annotations

import argparse
import math
import platform
import subprocess
import time
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from advantage_updating import LQREnv, LQRVectorEnv, discount_integrals

DT, GAMMA, NOISE = 0.03, 0.9, 0.1


class PythonLQREnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """The benchmark in plain Python: the baseline a user would write without our core."""

    def __init__(self, dt: float = DT, gamma: float = GAMMA, reward_noise_std: float = NOISE):
        i0, i1, i2 = discount_integrals(dt, gamma)
        self._c = (dt, i0, 2.0 * i1, i0 + i2, reward_noise_std)
        self._max_steps = math.ceil(10.0 / dt - 1e-9)
        self._bound = 1.0 + self._max_steps * dt
        b = np.float32(self._bound)
        self.observation_space = spaces.Box(-b, b, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._x, self._t = 0.0, 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._x, self._t = float(self.np_random.uniform(-1.0, 1.0)), 0
        return np.array([self._x], dtype=np.float32), {"x": self._x}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        dt, i0, two_i1, i02, noise = self._c
        u = min(max(float(action[0]), -1.0), 1.0)
        x = self._x
        reward = -(i0 * x * x + two_i1 * x * u + i02 * u * u)
        reward += noise * float(self.np_random.standard_normal())
        x += dt * u
        self._x = x
        self._t += 1
        b = self._bound
        obs = np.array([min(max(x, -b), b)], dtype=np.float32)
        return obs, reward, abs(x) > b, self._t >= self._max_steps, {"x": x}


def _timed(step: Callable[[], object], calls: int) -> float:
    """Seconds per call of ``step``."""
    t = time.perf_counter()
    for _ in range(calls):
        step()
    return (time.perf_counter() - t) / calls


def _best_of(sides: dict[str, tuple[Callable[[], object], int]], repeats: int) -> dict[str, float]:
    best = dict.fromkeys(sides, math.inf)
    for _ in range(repeats):
        for name, (step, calls) in sides.items():
            best[name] = min(best[name], _timed(step, calls))
    return best


def _calls(seconds_per_call: float, budget: float) -> int:
    return max(3, int(budget / seconds_per_call))


def _cycling(env: gymnasium.vector.VectorEnv, actions: list[np.ndarray]) -> Callable[[], None]:
    """A step of ``env`` with the next of ``actions``, cycling."""
    k = [0]

    def step() -> None:
        env.step(actions[k[0] % len(actions)])
        k[0] += 1

    return step


def vector_rows(
    sizes: list[int], repeats: int, budget: float, num_threads: int = 1
) -> list[tuple[int, float, float]]:
    rows = []
    for n in sizes:
        fast = LQRVectorEnv(n, dt=DT, gamma=GAMMA, reward_noise_std=NOISE, num_threads=num_threads)
        sync = gymnasium.vector.SyncVectorEnv(
            [lambda: LQREnv(dt=DT, gamma=GAMMA, reward_noise_std=NOISE) for _ in range(n)]
        )
        fast.reset(seed=0)
        sync.reset(seed=0)
        rng = np.random.default_rng(0)
        # Episodes of 334 steps: runs long enough to include the autoresets.
        actions = [rng.uniform(-1, 1, size=(n, 1)).astype(np.float32) for _ in range(16)]
        sides = {
            "fast": (_cycling(fast, actions), 0),
            "sync": (_cycling(sync, actions), 0),
        }
        probe = {name: _timed(f, 3) for name, (f, _) in sides.items()}
        sides = {name: (f, _calls(probe[name], budget)) for name, (f, _) in sides.items()}
        best = _best_of(sides, repeats)
        rows.append((n, n / best["fast"], n / best["sync"]))
        sync.close()
    return rows


def single_row(repeats: int, budget: float) -> tuple[float, float]:
    ours, plain = LQREnv(dt=DT, gamma=GAMMA, reward_noise_std=NOISE), PythonLQREnv()
    ours.reset(seed=0)
    plain.reset(seed=0)
    action = np.array([0.25], dtype=np.float32)

    def step(env: gymnasium.Env) -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    best = _best_of(
        {
            "ours": (lambda: step(ours), int(budget / 3e-6)),
            "plain": (lambda: step(plain), int(budget / 3e-6)),
        },
        repeats,
    )
    return best["ours"], best["plain"]


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown"


def thread_rows(n: int, repeats: int, budget: float, threads: int) -> tuple[float, float]:
    """Env-steps/s of LQRVectorEnv(n) on one thread and on ``threads``, side by side."""
    envs = {
        k: LQRVectorEnv(n, dt=DT, gamma=GAMMA, reward_noise_std=NOISE, num_threads=t)
        for k, t in (("one", 1), ("many", threads))
    }
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, size=(n, 1)).astype(np.float32) for _ in range(4)]
    sides = {}
    for k, env in envs.items():
        env.reset(seed=0)
        sides[k] = (_cycling(env, actions), 0)
    probe = {k: _timed(f, 3) for k, (f, _) in sides.items()}
    sides = {k: (f, _calls(probe[k], budget)) for k, (f, _) in sides.items()}
    best = _best_of(sides, repeats)
    return n / best["one"], n / best["many"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="short blocks (a smoke run)")
    parser.add_argument(
        "--threads",
        type=int,
        default=2,
        help="also time 262,144 envs with 1 and THREADS threads (1: skip)",
    )
    args = parser.parse_args()
    budget = 0.05 if args.quick else 0.3
    print(f"machine: {cpu_model()}; numpy {np.__version__}, gymnasium {gymnasium.__version__}")
    print(f"dt={DT}, gamma={GAMMA}, reward_noise_std={NOISE}; best of {args.repeats} blocks\n")
    print(
        "| envs | threads | LQRVectorEnv (env-steps/s) | SyncVectorEnv(LQREnv) (env-steps/s)",
        end="",
    )
    print(" | ratio |")
    print("|---:|---:|---:|---:|---:|")
    rows = [(1, r) for r in vector_rows([1, 64, 4096], args.repeats, budget)]
    for threads, (n, fast, sync) in rows:
        print(f"| {n} | {threads} | {fast:,.0f} | {sync:,.0f} | {fast / sync:,.1f}x |")
    if args.threads > 1:
        # The opt-in split only applies from 2 x 32,768 sub-environments on; compared with
        # LQRVectorEnv on one thread (SyncVectorEnv over 262,144 envs would take minutes).
        n = 262_144
        one, many = thread_rows(n, args.repeats, budget, args.threads)
        print(f"\n| {n} envs | env-steps/s | vs 1 thread |")
        print("|---|---:|---:|")
        print(f"| 1 thread | {one:,.0f} | 1.0x |")
        print(f"| {args.threads} threads | {many:,.0f} | {many / one:.2f}x |")
    ours, plain = single_row(args.repeats, budget)
    print("\n| single env step | us/step |")
    print("|---|---:|")
    print(f"| LQREnv.step (Rust core) | {ours * 1e6:.2f} |")
    print(f"| PythonLQREnv.step (plain Python, same arithmetic) | {plain * 1e6:.2f} |")
    print(f"| ratio plain / ours | {plain / ours:.2f} |")


if __name__ == "__main__":
    main()
