"""Deep advantage updating (DAU) as a stable-baselines3 algorithm.

Tallec, Blier and Ollivier, "Making Deep Q-learning Methods Robust to Time Discretization"
(ICML 2019, arXiv 1901.09732) carry Baird's advantage updating (1994) over to neural
networks: a value network V(s) and an advantage network A(s, a) scaled by 1/dt, so that the
action-dependent part of Q = V + dt A stays O(1) as the time step dt shrinks, where Q itself
(DDPG, DQN) keeps only an O(dt) trace of the action and its policy drowns in approximation
error. With every other dt-dependent quantity (discount, rewards, learning rates, exploration
noise) scaled by dt too, learning per second of physical time does not depend on dt.

Use it as any stable-baselines3 algorithm::

    import gymnasium as gym
    import advantage_updating  # registers LQR-v0
    from advantage_updating.sb3 import DAU

    env = gym.make("advantage_updating/LQR-v0", dt=0.01)
    model = DAU("MlpPolicy", env, gamma=0.9, seed=0)  # dt read from env.unwrapped.dt
    model.learn(total_timesteps=round(60 / 0.01))      # 60 seconds of physical time
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)

The update, for a minibatch of transitions (s, a, R, s', done) from the replay buffer,
with discount g = gamma**dt per step (the paper's eq. 18-19 on the LQR):

    A(s, a)  = A~(s, a) - A~(s, pi(s))       Box actions, pi the actor
             = A~(s, a) - max_b A~(s, b)     Discrete actions
    delta    = [R + (1 - done) g V(s') - V(s)] / dt - A(s, a)
    critic   minimizes mean(delta^2) over the parameters of V and A~
    actor    maximizes mean(A~(s, pi(s))) over the parameters of pi (Box only)

delta is the Bellman residual of V(s) + dt A(s, a) = R + g V(s') divided by dt: a reward
per second, which tends to r + ln(gamma) V + dV/dt as dt -> 0 (Baird's eq. 14), so it and
the logged ``train/critic_loss`` mean the same thing at every dt. R is the reward integrated
over the step (``reward="integral"``, as ``LQR-v0`` and :class:`~advantage_updating.wrappers.
TimeStep` return it) or the reward rate times dt (``reward="rate"``).

Choices, against the authors' code (github.com/ctallec/continuous-rl, ``cdau``/``ddau``:
its algorithm, not its code; the files cited are under its ``code/``) and why:

- **Normalization against the current policy** (A~(s, a) - A~(s, pi(s))), as the authors
  do (``critics/off_policy/advantage.py``, ``AdvantageCritic.optimize``), instead of
  Baird's separate normalizing update (eq. 13): with a network the subtraction makes
  A(s, pi(s)) = 0 exactly, with no extra rate to tune. Discrete actions subtract the
  maximum, which is the greedy policy's action (eq. 10).
- **Next advantage taken as zero** (the target uses V(s') only), as the authors (same
  function, "next_adv = 0 by definition"): with the normalization above, the greedy next
  action has A = 0 by definition.
- **No target network by default** (``target_time=0``), as the authors' DAU (``--tau
  0.0`` in their ``README.md``'s cdau command; ``parse.py``'s ``--tau`` help: "do not
  expect it to work with dau"): V moves by a small step per update, so bootstrapping from
  the current V is stable, and a target network would add a delay to tune.
  ``target_time`` > 0 gives V a Polyak target with that time constant in seconds (per
  update: 1 - exp(-seconds per update / target_time)), so it too means the same at every
  dt.
- **Time limits bootstrap**: a truncated transition's target keeps g V(s')
  (stable-baselines3's replay buffer turns ``TimeLimit.truncated`` into done = 0). The
  authors' critic treats truncation as termination: their ``TimeLimit`` wrapper sets
  ``done = True`` at the limit (``envs/wrappers.py``, ``TimeLimit.step``) and the target is
  ``(1 - done) * V(s')`` (``critics/off_policy/advantage.py``, ``optimize``); the mask
  ``weights * (1 - time_limit)`` that ``agents/off_policy/offline_agent.py``
  (``OfflineAgent.learn``) computes is passed to ``optimize``, which never reads
  ``weights`` or ``time_limit``.
- **Updates and learning rates per second**: the authors make ``learn_per_step = 50``
  gradient steps every ``steps_btw_train = 10`` steps of a vector of ``nb_train_env``
  environments (``agents/off_policy/offline_agent.py``, ``OfflineAgent.learn``; defaults
  in ``parse.py``: 10, 50 and 32 environments; 256 in their ``README.md``'s commands):
  5 gradient steps per vector step of 32-256 transitions, i.e. 5/dt per second of
  physical time, each with RMSprop at lr * dt (``optimizer.py``, ``setup_optimizer``), so
  that the parameters move at a dt-independent rate while the compute per second grows
  as 1/dt. Here the same rate holds with ``updates_per_second`` gradient steps per second
  of physical time (default 50: ``train_freq`` and ``gradient_steps`` follow from dt,
  e.g. 5 updates every step at dt = 0.1, one every 5 steps at dt = 0.004), each with
  ``learning_rate`` times the seconds per update. The parameters then follow the same path
  per second at every dt, a run costs the same compute per second of experience at every
  dt, and no step grows with dt. Measured on LQR-v0 (60 s, one environment, rates that
  learn at dt = 0.01) with *one* gradient step per environment step (1/dt per second: the
  authors' scaling with dt, but a fifth of their steps per vector step and one
  environment, so not their schedule): dt = 0.1 learned gains of 0.09 and 0.73 (k1 =
  0.905; 600 steps of 10 times the size); with 50 updates per second 0.83-0.94 over four
  seeds. The authors' schedule itself was not measured here.
- **Adam without momentum, averaging over physical time**: the squared-gradient average
  spans ``optimizer_time`` seconds (beta2 = exp(-seconds per update / optimizer_time)).
  The authors use RMSprop with alpha = 1 - dt for the same reason (``optimizer.py``,
  ``setup_optimizer``); Adam adds the bias correction that removes RMSprop's oversized
  first steps (lr / sqrt(1 - alpha)). Its per-parameter normalization also absorbs the
  different scales of V's gradient (O(1/dt) in delta) and A's (O(1)). Pass
  ``policy_kwargs={"optimizer_class": ..., "optimizer_kwargs": ...}`` to choose
  otherwise.
- **An actor slower than the critic** (``actor_learning_rate`` defaults to 1/5 of
  ``learning_rate``, the ratio of the authors' ``README.md`` commands, ``--lr 0.1
  --policy_lr 0.02``; their code parses ``--policy_lr`` (``parse.py``) but never reads it:
  the actor is built with the critic's ``lr`` (``config.py``, ``configure``;
  ``actors/off_policy/approximate.py``, ``ApproximateActor.configure``), so their actor
  runs at the critic's rate): an actor as fast as the critic follows the first, wrong
  estimates of A into tanh saturation (u = +-1 everywhere), where its gradient vanishes
  and it never recovers. Measured in the ``deep`` experiment on LQR-v0 (60 s, [64, 64]
  networks, 8 runs at dt = 0.1 to 0.003): 2 runs ended so with equal rates, 1 with the
  slower actor. It remains DAU's failure mode there; ``actor_penalty`` and the policy's
  ``layer_norm`` / ``last_layer`` options are the measures against it (off by default).
- **Smooth activations** (ELU, not ReLU): the actor climbs dA/da, and a ReLU network's
  A(s, .) is piecewise linear, its maximum on a kink. Measured on LQR-v0 at dt = 0.1:
  ReLU networks whose V and A matched k2 and k3 within 0.5% still put the argmax of A at
  a gain 7% below k1; ELU 3%. (The authors use ReLU after a LayerNorm in every hidden
  layer and zero the last layer's bias, ``models.py``, ``MLP``.)
- **Exploration in physical time**: an Ornstein-Uhlenbeck process with stationary std
  ``exploration_std`` and correlation time ``exploration_time`` seconds, stepped exactly
  (n' = n exp(-dt/tau) + std sqrt(1 - exp(-2 dt/tau)) eps), added to the actor's action
  (Box, in the [-1, 1]-scaled action) or to A~(s, .) before the argmax (Discrete, as the
  authors' coherent noise does, ``noises/coherent.py``, an Euler step of the same process).
  Independent noise per step, as in DDPG's usual setting,
  averages out over 1/dt steps and explores less and less as dt shrinks. For the same
  reason there is no uniform-random warm-up: ``learning_starts`` only delays training.
- **gamma per second**: ``gamma`` is the discount over one second; each step discounts by
  gamma**dt (:attr:`DAU.step_discount`).
- Not kept from the authors: their running normalization of observations (``models.py``,
  ``NormalizedMLP``, with ``--normalize_state``; use SB3's ``VecNormalize``). Their
  LayerNorm layers are the policy's ``layer_norm=True`` (off by default).
"""

# The extra is checked before its modules are imported (hence E402 below).
# ruff: noqa: E402
from advantage_updating._extras import require

require("sb3", "advantage_updating.dau (DAU)")

# The names imported "as" themselves are here as in the former single module
# advantage_updating/dau.py, by whose names pickles in SB3 saves (the policy class, the
# schedules, the noise) find them.
from advantage_updating.dau.algorithm import DAU
from advantage_updating.dau.algorithm import RewardKind as RewardKind
from advantage_updating.dau.policies import AdvantageNetwork as AdvantageNetwork
from advantage_updating.dau.policies import CnnPolicy, DAUPolicy, MlpPolicy, MultiInputPolicy
from advantage_updating.dau.policies import Critic as Critic
from advantage_updating.dau.policies import ValueNetwork as ValueNetwork
from advantage_updating.dau.timing import ACTOR_RATE_RATIO as ACTOR_RATE_RATIO
from advantage_updating.dau.timing import OrnsteinUhlenbeckNoise, update_schedule
from advantage_updating.dau.timing import _PerStep as _PerStep
from advantage_updating.dau.timing import _Scaled as _Scaled

__all__ = [
    "DAU",
    "CnnPolicy",
    "DAUPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "OrnsteinUhlenbeckNoise",
    "update_schedule",
]
