"""The deep experiment's fair protocol (advantage_updating.experiments.deep): the same
gradient steps per second and rates per second for every algorithm, the tuning grid chosen
at the largest dt on seeds of its own and then held fixed, the failure count, and the
presets' plumbing, run end to end on the tiny presets."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch

from advantage_updating.dau import ACTOR_RATE_RATIO, update_schedule
from advantage_updating.experiments import deep

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def model(**kw: Any) -> Any:
    spec = deep.Run(**{"env": "lqr", "dt": 0.03, "seed": 0, "budget": 2.0, "evals": 1, **kw})
    return deep._make_model(spec, deep._make_env(spec))


def step_lr(m: Any) -> float:
    opt = m.critic.optimizer if hasattr(m.critic, "optimizer") else m.policy.optimizer
    return float(opt.param_groups[0]["lr"])


@pytest.mark.parametrize("algorithm", ["dau", "ddpg", "sac"])
@pytest.mark.parametrize("dt", [0.1, 0.03, 0.003])
def test_every_algorithm_gets_the_same_updates_and_rate_per_second(
    algorithm: str, dt: float
) -> None:
    m = model(algorithm=algorithm, dt=dt, protocol="tuned", learning_rate=0.15, ent_coef=0.1)
    freq, steps = update_schedule(dt, deep.UPDATES_PER_SECOND)
    assert (m.train_freq.frequency, m.gradient_steps) == (freq, steps)
    seconds_per_update = dt * freq / steps
    assert step_lr(m) == pytest.approx(0.15 * seconds_per_update)
    # The discount per second: DAU takes it per second, SB3 per step.
    per_step = m.step_discount if algorithm == "dau" else m.gamma
    assert per_step == pytest.approx(0.9**dt)
    assert m.learning_starts == math.ceil(1.0 / dt)
    # The same network: [64, 64] with ELU in the tuned protocol.
    elus = [x for x in m.policy.modules() if isinstance(x, torch.nn.ELU)]
    relus = [x for x in m.policy.modules() if isinstance(x, torch.nn.ReLU)]
    assert elus and not relus
    if algorithm == "sac":
        assert float(m.ent_coef_tensor) == pytest.approx(0.1 * dt)
    # Each keeps its own actor-to-critic ratio: DAU's a fifth, SB3's one.
    ratio = ACTOR_RATE_RATIO if algorithm == "dau" else 1.0
    assert float(m.actor.optimizer.param_groups[0]["lr"]) == pytest.approx(ratio * step_lr(m))


def test_the_defaults_protocol_is_each_packages_defaults() -> None:
    dau, ddpg, sac = (model(algorithm=a) for a in ("dau", "ddpg", "sac"))
    freq, steps = update_schedule(0.03, deep.UPDATES_PER_SECOND)
    spu = 0.03 * freq / steps
    assert step_lr(dau) == pytest.approx(0.1 * spu)  # DAU: 0.1 per second
    assert step_lr(ddpg) == pytest.approx(1e-3) and step_lr(sac) == pytest.approx(3e-4)
    assert sac.ent_coef == "auto"
    assert any(isinstance(x, torch.nn.ReLU) for x in ddpg.policy.modules())


def test_dau_variants_set_their_options() -> None:
    assert model(algorithm="dau", variant="penalty").actor_penalty == 0.01
    ln = model(algorithm="dau", variant="layernorm")
    assert ln.policy.layer_norm and ln.policy.last_layer == "zero_bias"
    assert model(algorithm="dau", variant="zero_last").policy.last_layer == "zero"
    with pytest.raises(ValueError, match="variant"):
        model(algorithm="ddpg", variant="penalty")
    with pytest.raises(ValueError, match="protocol"):
        model(algorithm="dau", protocol="fair")


def test_the_grid_runs_at_the_largest_dt_on_seeds_after_the_reported_ones() -> None:
    specs = deep.runs("tiny", seed=7)
    tune = [r for r in specs if r.stage == "tune"]
    reported = [r for r in specs if r.stage == "eval"]
    assert {r.dt for r in tune} == {0.1}
    assert {r.seed for r in reported} == {7}
    assert {r.seed for r in tune} == {8}
    assert deep.seed_span("tiny") == 2
    # SAC's grid also spans its entropy; the others take none.
    assert {(r.algorithm, r.ent_coef) for r in tune} == {
        ("dau", None),
        ("ddpg", None),
        ("sac", 0.1),
    }
    assert all(r.protocol == "defaults" for r in reported)


def _row(algo: str, lr: float, seed: int, ratio: float, stage: str = "tune") -> dict[str, Any]:
    return dict(
        env="lqr",
        algorithm=algo,
        dt=0.1,
        seed=seed,
        budget=2.0,
        evals=1,
        protocol="tuned",
        learning_rate=lr,
        ent_coef=None,
        variant="plain",
        stage=stage,
        steps=20,
        time=2.0,
        gain=0.9,
        k1=0.905,
        return_ratio=ratio,
    )


def test_choose_takes_the_best_median_over_the_tuning_seeds() -> None:
    rows = [
        # lr 0.05: median of (1.1, 5.0, 1.2) = 1.2; lr 0.15: median of (1.0, 1.3, 9.0) = 1.3
        *(_row("dau", 0.05, s, r) for s, r in enumerate((1.1, 5.0, 1.2))),
        *(_row("dau", 0.15, s, r) for s, r in enumerate((1.0, 1.3, 9.0))),
        # Reported runs never enter the choice, however good.
        _row("dau", 0.5, 0, 1.0, stage="eval"),
    ]
    assert deep.choose(rows) == {("lqr", "dau", "plain"): (0.05, None)}
    # A diverged run (a non-finite measurement) scores worst, not as NaN.
    nan = [_row("ddpg", 0.05, 0, math.nan), _row("ddpg", 0.15, 0, 50.0)]
    assert deep.choose(nan) == {("lqr", "ddpg", "plain"): (0.15, None)}
    chosen = deep.choose(rows)
    tuned = deep.tuned_runs(
        "tiny",
        {
            **chosen,
            **{
                ("lqr", a, v): (0.15, 0.1 if a == "sac" else None)
                for a, v in (("dau", "penalty"), ("ddpg", "plain"), ("sac", "plain"))
            },
        },
    )
    assert {(r.algorithm, r.variant, r.learning_rate) for r in tuned if r.dt == 0.03} == {
        ("dau", "plain", 0.05),
        ("dau", "penalty", 0.15),
        ("ddpg", "plain", 0.15),
        ("sac", "plain", 0.15),
    }
    assert all(r.protocol == "tuned" and r.stage == "eval" for r in tuned)


@pytest.mark.parametrize(
    ("gain", "ratio", "fails"),
    [
        (0.9, 1.01, False),
        (0.9, 2.01, True),  # return more than twice V*
        (0.9, 1.99, False),
        (0.44, 1.5, True),  # gain off k1 by more than half of k1
        (0.46, 1.5, False),
        (1.34, 1.5, False),
        (1.36, 1.5, True),
        (-0.05, 96.0, True),  # the saturated actor of the issue
    ],
)
def test_failure_is_a_return_over_twice_v_star_or_a_gain_off_by_half(
    gain: float, ratio: float, fails: bool
) -> None:
    assert deep.failed({"gain": gain, "k1": 0.9, "return_ratio": ratio}) is fails


def test_cartpole_runs_dau_against_dqn_and_pendulum_dau_ddpg_and_sac() -> None:
    for env, algos in (("cartpole", ("dau", "dqn")), ("pendulum", ("dau", "ddpg", "sac"))):
        full = [r for r in deep.runs("full") if r.env == env]
        assert {r.algorithm for r in full} == set(algos)
        dts = sorted({r.dt for r in full})
        assert dts[-1] / dts[0] >= 20  # dt spanning at least a factor 20
    spec = deep.Run("cartpole", "dqn", 0.01, 0, 0.3, 1, protocol="tuned", learning_rate=0.05)
    m = deep._make_model(spec, deep._make_env(spec))
    assert m.target_update_interval == 100  # one second of physical time
    rows = deep.run(spec)
    assert rows[0]["return"] > 0  # CartPole: a positive reward per second until it falls
    spec = deep.Run("pendulum", "dau", 0.01, 0, 0.3, 1)
    (row,) = deep.run(spec)
    assert row["return"] < 0 and row["steps"] == 30


def test_the_tiny_preset_runs_both_stages_and_reports_them(tmp_path: Path) -> None:
    rows = deep.run_preset("tiny", tmp_path / "out", jobs=2)
    assert len(rows) == deep.count("tiny") * 2  # two measurements per run
    out = tmp_path / "out"
    for name in ("deep.csv", "deep.md", "deep_lqr.png", "deep_lqr_gain.png"):
        assert (out / name).stat().st_size > 0
    back = deep.read_csv(out / "deep.csv")
    assert [(r["protocol"], r["stage"], r["learning_rate"]) for r in back] == [
        (r["protocol"], r["stage"], r["learning_rate"]) for r in rows
    ]
    chosen = deep.choose(rows)
    tuned = [r for r in rows if r["protocol"] == "tuned" and r["stage"] == "eval"]
    assert {r["dt"] for r in tuned} == {0.1, 0.03}
    for r in tuned:
        assert (r["learning_rate"], r["ent_coef"]) == chosen[("lqr", r["algorithm"], r["variant"])]
    md = (out / "deep.md").read_text()
    assert "### The tuned protocol's grid" in md and "### Protocol: tuned" in md
    assert "### Protocol: defaults" in md and "| failed |" in md
    # The failed column counts the failed seeds of each row's runs, as failed() says.
    final = [r for r in deep._final(rows) if r["stage"] == "eval" and r["protocol"] == "tuned"]
    for r in final:
        label = "DAU penalty" if r["variant"] == "penalty" else deep.LABELS[r["algorithm"]]
        line = f"| {r['dt']:g} | {r['k1']:.3f} | {label} | {r['gain']:.3f} |"
        tuned_part = md.split("### Protocol: tuned")[1].split("### Protocol: defaults")[0]
        (found,) = [x for x in tuned_part.splitlines() if x.startswith(line)]
        assert found.endswith(f"| {int(deep.failed(r))}/1 |")
    assert np.isfinite([r["return_ratio"] for r in rows]).all()


def test_the_failure_sweep_preset_runs_dau_alone_in_every_variant() -> None:
    specs = deep.runs("failures")
    assert {r.algorithm for r in specs} == {"dau"}
    assert {r.variant for r in specs} == set(deep.VARIANTS)
    assert {r.dt for r in specs} == {0.1, 0.03, 0.01, 0.003}
    per = {(r.dt, r.variant) for r in specs}
    assert all(sum(1 for r in specs if (r.dt, r.variant) == k) >= 20 for k in per)
    tiny = deep.runs("failures-tiny")
    rows = deep.sweep([r for r in tiny if r.dt == 0.1][:4], jobs=2)
    assert {r["variant"] for r in rows} == {"plain", "penalty"}
