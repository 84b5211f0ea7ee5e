"""The networks of deep advantage updating: V(s), A~(s, a), the critic holding both, the
actor (Box actions), and the policies that build them."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    get_actor_critic_arch,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.td3.policies import Actor
from torch import nn

__all__ = [
    "LAST_LAYER_INITS",
    "AdvantageNetwork",
    "CnnPolicy",
    "Critic",
    "DAUPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "ValueNetwork",
]

#: The initializations of a network's last layer (the policy's ``last_layer``): PyTorch's
#: default, the authors' (bias zeroed, weights default: ``code/models.py``, ``MLP``, of
#: ctallec/continuous-rl), or weights and bias zeroed (the network starts at 0 everywhere:
#: the actor at u = 0, away from tanh's saturation).
LAST_LAYER_INITS = ("default", "zero_bias", "zero")


def _mlp(
    n_in: int,
    n_out: int,
    arch: list[int],
    activation_fn: type[nn.Module],
    layer_norm: bool = False,
    last_layer: str = "default",
    squash_output: bool = False,
) -> list[nn.Module]:
    """SB3's ``create_mlp``, with a LayerNorm after each hidden Linear when ``layer_norm``
    (Linear, LayerNorm, activation, as the authors' ``MLP``) and the last Linear
    initialized as ``last_layer`` says (:data:`LAST_LAYER_INITS`)."""
    layers: list[nn.Module] = []
    width = n_in
    for h in arch:
        layers.append(nn.Linear(width, h))
        if layer_norm:
            layers.append(nn.LayerNorm(h))
        layers.append(activation_fn())
        width = h
    last = nn.Linear(width, n_out)
    if last_layer in ("zero_bias", "zero"):
        nn.init.zeros_(last.bias)
    if last_layer == "zero":
        nn.init.zeros_(last.weight)
    layers.append(last)
    if squash_output:
        layers.append(nn.Tanh())
    return layers


class ValueNetwork(BaseModel):
    """V(s): features -> MLP -> 1."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        layer_norm: bool = False,
        last_layer: str = "default",
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.v_net = nn.Sequential(
            *_mlp(features_dim, 1, net_arch, activation_fn, layer_norm, last_layer)
        )

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        return self.v_net(self.extract_features(obs, self.features_extractor))


class AdvantageNetwork(BaseModel):
    """The unnormalized advantage A~: A~(s, a) for Box actions (state features and action
    concatenated, as SB3's ``ContinuousCritic``), A~(s, .) over the actions for Discrete."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        layer_norm: bool = False,
        last_layer: str = "default",
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.discrete = isinstance(action_space, spaces.Discrete)
        if self.discrete:
            n_out, n_in = int(action_space.n), features_dim  # type: ignore[attr-defined]
        else:
            n_out, n_in = 1, features_dim + get_action_dim(action_space)
        layers = _mlp(n_in, n_out, net_arch, activation_fn, layer_norm, last_layer)
        self.a_net = nn.Sequential(*layers)

    def forward(self, obs: PyTorchObs, actions: th.Tensor | None = None) -> th.Tensor:
        """A~(s, a), shape (batch, 1); for Discrete without ``actions``, A~(s, .)."""
        features = self.extract_features(obs, self.features_extractor)
        if self.discrete:
            scores = self.a_net(features)
            if actions is None:
                return scores
            return scores.gather(1, actions.long().reshape(-1, 1))
        assert actions is not None, "Box actions: A~(s, a) needs the actions"
        return self.a_net(th.cat([features, actions], dim=1))


class Critic(nn.Module):
    """V and A~, each with its own features extractor, trained together by one optimizer."""

    optimizer: th.optim.Optimizer

    def __init__(self, value: ValueNetwork, advantage: AdvantageNetwork) -> None:
        super().__init__()
        self.value = value
        self.advantage = advantage

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class DAUPolicy(BasePolicy):
    """Networks of :class:`DAU`: the value V(s), the unnormalized advantage A~ and, for Box
    actions, the deterministic actor pi(s) (SB3's TD3 actor: an MLP with tanh output).

    For Discrete actions the policy is argmax_a A~(s, a) and there is no actor.

    :param net_arch: hidden layers, a list for all networks or ``dict(pi=[...], qf=[...])``
        (``qf`` for V and A~); default [64, 64] for vector observations.
    :param optimizer_class, optimizer_kwargs: the optimizer of every network; the
        algorithm passes its own default (see :class:`DAU`).
    :param share_features_extractor: False, the only choice: V, A~ and the actor each have
        their own features extractor (True is refused; SB3's TD3 and SAC can share one).
    :param layer_norm: a LayerNorm after every hidden layer's Linear, in every network (V,
        A~, the actor), as the authors' ``MLP`` (``code/models.py`` of
        ctallec/continuous-rl: Linear, LayerNorm, ReLU). Default False.
    :param last_layer: the last Linear's initialization in every network, one of
        :data:`LAST_LAYER_INITS`: ``"default"`` (PyTorch's), ``"zero_bias"`` (the authors':
        bias zeroed, weights default) or ``"zero"`` (weights and bias: every network starts
        at 0, the actor at u = 0).
    """

    actor: Actor | None
    critic: Critic
    value_target: ValueNetwork

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ELU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_lr_schedule: Schedule | None = None,
        share_features_extractor: bool = False,
        layer_norm: bool = False,
        last_layer: str = "default",
    ) -> None:
        if not isinstance(layer_norm, bool):
            raise ValueError(f"layer_norm must be True or False, got {layer_norm!r}")
        if last_layer not in LAST_LAYER_INITS:
            raise ValueError(
                f"last_layer must be one of {', '.join(map(repr, LAST_LAYER_INITS))}, "
                f"got {last_layer!r}"
            )
        self.layer_norm = layer_norm
        self.last_layer = last_layer
        if share_features_extractor is not False:
            raise ValueError(
                "share_features_extractor must be False: V, A~ and the actor each have their "
                "own features extractor (the critic's loss is a reward per second, whose "
                "gradient in V is 1/dt times that in A~, the actor's is A~ alone: a shared "
                f"extractor would be pulled at scales that change with dt), got "
                f"{share_features_extractor!r}"
            )
        discrete = isinstance(action_space, spaces.Discrete)
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=not discrete,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [256, 256] if features_extractor_class == NatureCNN else [64, 64]
        actor_arch, critic_arch = get_actor_critic_arch(net_arch)
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.discrete = discrete
        self._actor_arch = actor_arch
        self._critic_arch = critic_arch
        self.actor_lr_schedule = actor_lr_schedule
        self._build(lr_schedule)

    def _net_kwargs(self, arch: list[int]) -> dict[str, Any]:
        extractor = self.make_features_extractor()
        return dict(
            observation_space=self.observation_space,
            action_space=self.action_space,
            net_arch=arch,
            features_extractor=extractor,
            features_dim=extractor.features_dim,
            activation_fn=self.activation_fn,
            normalize_images=self.normalize_images,
        )

    def _options(self) -> dict[str, Any]:
        return dict(layer_norm=self.layer_norm, last_layer=self.last_layer)

    def _build(self, lr_schedule: Schedule) -> None:
        self.critic = Critic(
            ValueNetwork(**self._net_kwargs(self._critic_arch), **self._options()),
            AdvantageNetwork(**self._net_kwargs(self._critic_arch), **self._options()),
        ).to(self.device)
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )
        self.value_target = ValueNetwork(
            **self._net_kwargs(self._critic_arch), **self._options()
        ).to(self.device)
        self.value_target.load_state_dict(self.critic.value.state_dict())
        self.value_target.set_training_mode(False)
        if self.discrete:
            self.actor = None
        else:
            actor_schedule = self.actor_lr_schedule or lr_schedule
            kwargs = self._net_kwargs(self._actor_arch)
            actor = Actor(**kwargs)  # type: ignore[arg-type]
            if self.layer_norm or self.last_layer != "default":
                # SB3's TD3 actor, its mu rebuilt with the options (the same layers
                # otherwise: Linear and activation, then Linear and Tanh).
                actor.mu = nn.Sequential(
                    *_mlp(
                        kwargs["features_dim"],
                        get_action_dim(self.action_space),
                        self._actor_arch,
                        self.activation_fn,
                        self.layer_norm,
                        self.last_layer,
                        squash_output=True,
                    )
                )
            self.actor = actor.to(self.device)
            self.actor.optimizer = self.optimizer_class(
                self.actor.parameters(),
                lr=actor_schedule(1),  # type: ignore[call-arg]
                **self.optimizer_kwargs,
            )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                layer_norm=self.layer_norm,
                last_layer=self.last_layer,
            )
        )
        return data

    def advantage_scores(self, obs: PyTorchObs) -> th.Tensor:
        """A~(s, .) over the actions (Discrete only)."""
        return self.critic.advantage(obs)

    def greedy_action(self, obs: PyTorchObs) -> th.Tensor:
        """pi(s): the actor's action (Box, in [-1, 1]) or argmax A~ (Discrete)."""
        if self.actor is None:
            return self.advantage_scores(obs).argmax(dim=1).reshape(-1)
        return self.actor(obs)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        # The policy is deterministic; exploration noise is the algorithm's.
        return self.greedy_action(observation)

    def set_training_mode(self, mode: bool) -> None:
        self.critic.set_training_mode(mode)
        if self.actor is not None:
            self.actor.set_training_mode(mode)
        self.training = mode


MlpPolicy = DAUPolicy


class CnnPolicy(DAUPolicy):
    """:class:`DAUPolicy` with SB3's NatureCNN features extractor, for images."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(*args, **kwargs)


class MultiInputPolicy(DAUPolicy):
    """:class:`DAUPolicy` with SB3's CombinedExtractor, for Dict observations."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(*args, **kwargs)
