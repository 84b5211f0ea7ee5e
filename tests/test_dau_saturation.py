"""DAU's options against actor saturation: the pre-tanh penalty (``actor_penalty``) and the
policy's ``layer_norm`` / ``last_layer`` (the authors' LayerNorm, code/models.py of
ctallec/continuous-rl), with stable-baselines3's conventions: save/load keeps them, bad
values are refused naming the argument.

Oracles: the default networks are SB3's ``create_mlp`` layer for layer and draw for draw
(so the defaults did not change); the pre-tanh output is atanh of the action; a penalty that
dominates the actor's loss pulls a saturated actor's pre-tanh output towards 0, and without
it the same run does not.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from advantage_updating import LQREnv
from advantage_updating.dau.policies import DAUPolicy, _mlp
from advantage_updating.sb3 import DAU

X = np.linspace(-0.9, 0.9, 7, dtype=np.float32)[:, None]


pytestmark = pytest.mark.usefixtures("torch_one_thread")


def env(dt: float = 0.1) -> LQREnv:
    return LQREnv(dt=dt, gamma=0.9, episode_time=3.0)


def fast(**kw: Any) -> dict[str, Any]:
    policy_kwargs = {"net_arch": [16, 16], **kw.pop("policy_kwargs", {})}
    return dict(
        batch_size=32,
        updates_per_second=10.0,
        learning_starts=10,
        seed=0,
        policy_kwargs=policy_kwargs,
        **kw,
    )


def networks(model: DAU) -> dict[str, nn.Module]:
    assert model.actor is not None
    return {
        "actor": model.actor.mu,
        "value": model.critic.value.v_net,
        "advantage": model.critic.advantage.a_net,
        "target": model.value_target.v_net,
    }


def test_the_default_networks_are_sb3s_create_mlp_draw_for_draw() -> None:
    for squash in (False, True):
        torch.manual_seed(3)
        ours = nn.Sequential(*_mlp(3, 2, [8, 5], nn.ELU, squash_output=squash))
        torch.manual_seed(3)
        theirs = nn.Sequential(*create_mlp(3, 2, [8, 5], nn.ELU, squash_output=squash))
        assert [type(m) for m in ours] == [type(m) for m in theirs]
        for a, b in zip(ours.parameters(), theirs.parameters(), strict=True):
            assert torch.equal(a, b)


def test_layer_norm_follows_every_hidden_linear_in_every_network() -> None:
    model = DAU("MlpPolicy", env(), **fast(policy_kwargs={"layer_norm": True}))
    for name, net in networks(model).items():
        kinds = [type(m) for m in net]
        # Linear, LayerNorm, activation per hidden layer, then the last Linear (and Tanh).
        expected = [nn.Linear, nn.LayerNorm, nn.ELU] * 2 + [nn.Linear]
        if name == "actor":
            expected.append(nn.Tanh)
        assert kinds == expected, name
    plain = DAU("MlpPolicy", env(), **fast())
    for net in networks(plain).values():
        assert not any(isinstance(m, nn.LayerNorm) for m in net)


@pytest.mark.parametrize("last_layer", ["zero_bias", "zero"])
def test_last_layer_initializations(last_layer: str) -> None:
    model = DAU("MlpPolicy", env(), **fast(policy_kwargs={"last_layer": last_layer}))
    for name, net in networks(model).items():
        last = [m for m in net if isinstance(m, nn.Linear)][-1]
        assert torch.count_nonzero(last.bias) == 0, name
        assert (torch.count_nonzero(last.weight) == 0) == (last_layer == "zero"), name
    if last_layer == "zero":
        u, _ = model.predict(X, deterministic=True)
        assert np.all(u == 0.0)  # the actor starts at u = 0, away from saturation


def test_the_pre_tanh_output_is_atanh_of_the_action() -> None:
    model = DAU("MlpPolicy", env(), **fast())
    obs = torch.as_tensor(X)
    with torch.no_grad():
        z = model._pre_tanh(obs)
        u = model.actor(obs)
    assert torch.allclose(z, torch.atanh(u), atol=1e-5)


def saturated_run(actor_penalty: float) -> tuple[float, float]:
    """|z| (mean over X) before and after 2 s of training of an actor whose last bias
    puts it at u ~ +1 (z ~ 4), with the critic frozen (learning rate 0)."""
    model = DAU(
        "MlpPolicy",
        env(),
        **fast(learning_rate=0.0, actor_learning_rate=1.0, actor_penalty=actor_penalty),
    )
    assert model.actor is not None
    with torch.no_grad():
        model.actor.mu[-2].bias.fill_(4.0)
        before = model._pre_tanh(torch.as_tensor(X)).abs().mean().item()
    model.learn(30)
    with torch.no_grad():
        after = model._pre_tanh(torch.as_tensor(X)).abs().mean().item()
    return before, after


def test_a_dominant_penalty_pulls_a_saturated_actor_back_and_none_does_not() -> None:
    before, after = saturated_run(100.0)
    assert after < 0.5 * before
    before0, after0 = saturated_run(0.0)
    assert before0 == before
    assert after0 > 0.9 * before0


def test_the_options_survive_save_and_load(tmp_path: Path) -> None:
    kw = fast(actor_penalty=0.01, policy_kwargs={"layer_norm": True, "last_layer": "zero_bias"})
    model = DAU("MlpPolicy", env(), **kw)
    model.learn(30)
    model.save(tmp_path / "m.zip")
    loaded = DAU.load(tmp_path / "m.zip", env=env())
    assert loaded.actor_penalty == 0.01
    assert loaded.policy.layer_norm is True and loaded.policy.last_layer == "zero_bias"
    assert any(isinstance(m, nn.LayerNorm) for m in loaded.actor.mu)
    a, _ = model.predict(X, deterministic=True)
    b, _ = loaded.predict(X, deterministic=True)
    assert np.array_equal(a, b)
    # The policy alone, as SB3's policy.save / Policy.load.
    model.policy.save(tmp_path / "policy.pth")
    policy = DAUPolicy.load(tmp_path / "policy.pth")
    assert policy.layer_norm is True and policy.last_layer == "zero_bias"
    c, _ = policy.predict(X, deterministic=True)
    assert np.array_equal(a, c)
    # Training goes on after loading, with the penalty.
    loaded.learn(20)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"actor_penalty": -0.1}, ValueError, "actor_penalty"),
        ({"actor_penalty": float("nan")}, ValueError, "actor_penalty"),
        ({"actor_penalty": float("inf")}, ValueError, "actor_penalty"),
        ({"actor_penalty": "0.1"}, TypeError, "actor_penalty"),
        ({"actor_penalty": True}, TypeError, "actor_penalty"),
        ({"policy_kwargs": {"layer_norm": 1}}, ValueError, "layer_norm"),
        ({"policy_kwargs": {"layer_norm": "yes"}}, ValueError, "layer_norm"),
        ({"policy_kwargs": {"last_layer": "zeros"}}, ValueError, "last_layer"),
        ({"policy_kwargs": {"last_layer": None}}, ValueError, "last_layer"),
    ],
)
def test_bad_values_are_refused_naming_the_argument(
    kwargs: dict[str, Any], error: type, match: str
) -> None:
    with pytest.raises(error, match=match):
        DAU("MlpPolicy", env(), **kwargs)


def test_load_checks_the_penalty_and_discrete_actions_refuse_it(tmp_path: Path) -> None:
    DAU("MlpPolicy", env(), **fast()).save(tmp_path / "m.zip")
    with pytest.raises(ValueError, match="actor_penalty"):
        DAU.load(tmp_path / "m.zip", actor_penalty=-1.0)
    assert DAU.load(tmp_path / "m.zip", actor_penalty=0.5).actor_penalty == 0.5
    cartpole = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="actor_penalty"):
        DAU("MlpPolicy", cartpole, dt=0.02, actor_penalty=0.1)
    # The policy options apply to Discrete actions' networks too.
    model = DAU("MlpPolicy", cartpole, dt=0.02, policy_kwargs={"layer_norm": True})
    assert any(isinstance(m, nn.LayerNorm) for m in model.critic.advantage.a_net)
