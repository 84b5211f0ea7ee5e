"""Speed of the Rust learners against a plain vectorized NumPy version of the same protocol.

Both run the paper's protocol (notes section 5) on the same configuration, side by side in
one process, single thread, timed in turns: per time step and system, a uniform state, an
exploration coin and exploratory action (from one uniform draw), the greedy action, the
exact transition and reinforcement, the learning update (eq. 11 and 12 for advantage
updating, eq. 7 for Q-learning), one normalizing update (eq. 13, advantage updating) and the
divergence check (weights still finite, the learners' default). Both readings of the greedy
action are timed (``box``: the maximum over [-1, 1]; ``linear``: the linear policy's clipped
action). Prints system-updates per second and the ratio, at 100 and 100,000 systems.

``--threads`` instead times one ``learn`` of the Rust learners on 1, 2 and all the cores
(``learn(..., threads=t)``, side by side, timed in turns) and prints each count's speed-up
over one thread at 100 and 100,000 systems.

Run: .venv/bin/python benches/bench_learners.py  (after a release build: scripts/setup.sh)
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from advantage_updating import AdvantageUpdating, QLearning, discount_integrals  # noqa: E402
from advantage_updating.experiments.reproduce import cpu_model  # noqa: E402

DT, GAMMA, RATE, P = 0.03, 0.9, 0.3, 0.5


class NumpyLearner:
    """The protocol for n systems at once with NumPy arrays; `advantage` picks the learner."""

    def __init__(self, n, advantage, linear=False, seed=0):
        self.n, self.advantage = n, advantage
        self.greedy = self.linear_greedy if linear else self.box_greedy
        self.rng = np.random.default_rng(seed)
        self.w = self.rng.uniform(-1e-4, 1e-4, size=(4, n))
        i0, i1, i2 = discount_integrals(DT, GAMMA)
        self.c = (i0, 2 * i1, i0 + i2)
        self.g = GAMMA**DT
        self.diverged = np.zeros(n, dtype=bool)

    @staticmethod
    def linear_greedy(w2, w3, w4, x):
        b = w3 * x
        with np.errstate(divide="ignore", invalid="ignore"):
            v = b * (-0.5 / w4)
        u = np.clip(np.where(np.isnan(v), 0.0, v), -1.0, 1.0)
        return u, w2 * x * x + b * u + w4 * u * u

    @staticmethod
    def box_greedy(w2, w3, w4, x):
        b = w3 * x
        concave = w4 < 0
        vertex = np.clip(-b / (2 * np.where(concave, w4, -1.0)), -1.0, 1.0)
        u = np.where(concave, vertex, np.where(b >= 0, 1.0, -1.0))
        return u, w2 * x * x + b * u + w4 * u * u

    def step(self):
        n, rng = self.n, self.rng
        w1, w2, w3, w4 = self.w
        x = rng.uniform(-1.0, 1.0, n)
        # One draw gives the coin and, when it explores, the action (as the Rust kernels):
        # given v < P, v / P is uniform on [0, 1).
        v = rng.random(n)
        explore = v < P
        u_explore = v * (2.0 / P) - 1.0
        u_greedy, a_ref_old = self.greedy(w2, w3, w4, x)
        u = np.where(explore, u_explore, u_greedy)
        xn = x + DT * u
        r = -(self.c[0] * x * x + self.c[1] * x * u + self.c[2] * u * u)
        if self.advantage:
            target = a_ref_old + (r + self.g * w1 * xn * xn - w1 * x * x) / DT
        else:
            target = r + self.g * self.greedy(w2, w3, w4, xn)[1]
        a = RATE * (target - (w2 * x * x + w3 * x * u + w4 * u * u))
        n2, n3, n4 = w2 + a * x * x, w3 + a * x * u, w4 + a * u * u
        n1 = w1
        if self.advantage:
            a_ref_new = self.greedy(n2, n3, n4, x)[1]
            n1 = w1 + RATE * ((a_ref_new - a_ref_old) / RATE) * x * x
            xs = rng.uniform(-1.0, 1.0, n)
            us = rng.uniform(-1.0, 1.0, n)
            a = -RATE * self.greedy(n2, n3, n4, xs)[1]
            n2, n3, n4 = n2 + a * xs * xs, n3 + a * xs * us, n4 + a * us * us
        new = np.stack([n1, n2, n3, n4])
        ok = np.all(np.isfinite(new), axis=0) & ~self.diverged
        self.diverged |= ~ok
        self.w = np.where(ok, new, self.w)

    def learn(self, steps):
        for _ in range(steps):
            self.step()


def rates(runs, repeats):
    """Best system-updates per second of each (run, n, steps) in `runs`, timed in turns
    (one of each per round), so that a change in the machine's speed during the benchmark
    (a busy neighbour, the clock) reaches both sides of a ratio alike."""
    best = [math.inf] * len(runs)
    for _ in range(repeats):
        for i, (run, _, steps) in enumerate(runs):
            t = time.perf_counter()
            run(steps)
            best[i] = min(best[i], time.perf_counter() - t)
    return [n * steps / b for (_, n, steps), b in zip(runs, best, strict=True)]


def one_thread(learner):
    return lambda steps: learner.learn(steps, threads=1)


def thread_counts():
    """1, 2 and all the cores (fewer when the machine has fewer)."""
    return sorted({1, min(2, os.cpu_count() or 1), os.cpu_count() or 1})


def threads_table(rows):
    """Prints the threads sweep: rows of (learner, reading, systems, {threads: upd/s})."""
    counts = thread_counts()
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(
        "| learner | reading | systems | "
        + " | ".join(f"{t} thread{'s' if t > 1 else ''} (upd/s)" for t in counts)
        + " | "
        + " | ".join(f"speed-up at {t}" for t in counts[1:])
        + " |"
    )
    print("|---|---|---:|" + "---:|" * (2 * len(counts) - 1))
    for name, reading, n, measured in rows:
        rate = measured()
        cells = [f"{rate[t]:.3g}" for t in counts] + [
            f"{rate[t] / rate[1]:.2f}x" for t in counts[1:]
        ]
        print(f"| {name} | {reading} | {n:,} | " + " | ".join(cells) + " |", flush=True)
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def sweep_threads(args):
    """One learn of each Rust learner on 1, 2 and all threads, timed in turns."""

    def measured(advantage, reading, n):
        def run():
            kw = {"explore_prob": P, "maximizer": reading}
            runs = []
            for t in thread_counts():
                if advantage:
                    learner = AdvantageUpdating(n, DT, GAMMA, RATE, RATE, RATE, **kw)
                else:
                    learner = QLearning(n, DT, GAMMA, RATE, **kw)
                learner.learn(2)
                runs.append(
                    (
                        lambda s, ln=learner, t=t: ln.learn(s, threads=t),
                        n,
                        max(2, int(args.updates // n)),
                    )
                )
            return dict(zip(thread_counts(), rates(runs, args.repeats), strict=True))

        return run

    rows = [
        (name, reading, n, measured(advantage, reading, n))
        for name, advantage in (("advantage updating", True), ("Q-learning", False))
        for reading in ("box", "linear")
        for n in (100, 100_000)
    ]
    threads_table(rows)


def main():
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--updates", type=float, default=2e7, help="Rust system-updates per run")
    parser.add_argument("--repeats", type=int, default=5, help="rounds of timing (best kept)")
    parser.add_argument(
        "--threads", action="store_true", help="time one learn on 1, 2 and all threads instead"
    )
    args = parser.parse_args()
    if args.threads:
        print(f"CPU: {cpu_model()}, {os.cpu_count()} logical cores, threads {thread_counts()}")
        sweep_threads(args)
        return
    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical cores, single thread")
    print(f"numpy {np.__version__}, Python {platform.python_version()}")
    print(f"dt = {DT}, gamma = {GAMMA}, rates = {RATE}, explore_prob = {P}\n")
    header = (
        f"{'learner':<20}{'reading':>8}{'systems':>9}{'NumPy (upd/s)':>16}{'Rust (upd/s)':>16}"
        f"{'ratio':>9}"
    )
    print(header)
    print("-" * len(header))
    for name, advantage in (("advantage updating", True), ("Q-learning", False)):
        for reading in ("box", "linear"):
            for n in (100, 100_000):
                ref = NumpyLearner(n, advantage, linear=reading == "linear")
                np_steps = max(2, int(2e5 // n) if n < 1000 else int(2e6 // n))
                ref.learn(2)
                kw = {"explore_prob": P, "maximizer": reading}
                if advantage:
                    learner = AdvantageUpdating(n, DT, GAMMA, RATE, RATE, RATE, **kw)
                else:
                    learner = QLearning(n, DT, GAMMA, RATE, **kw)
                learner.learn(2)
                rust_steps = max(2, int(args.updates // n))
                numpy_rate, rust_rate = rates(
                    [(ref.learn, n, np_steps), (one_thread(learner), n, rust_steps)], args.repeats
                )
                print(
                    f"{name:<20}{reading:>8}{n:>9,}{numpy_rate:>16.3g}{rust_rate:>16.3g}"
                    f"{rust_rate / numpy_rate:>8.0f}x"
                )


if __name__ == "__main__":
    main()
