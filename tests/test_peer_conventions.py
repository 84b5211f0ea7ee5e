"""The vector adapters against the conventions their peers' own test suites pin down.

Each test states a convention of gymnasium's ``tests/vector/`` or stable-baselines3's
``tests/test_vec_envs.py`` (named in its docstring) and checks it, with the same
assertions, on the reference over ``LQREnv`` objects (``SyncVectorEnv``, ``DummyVecEnv``)
and on this package's class (``LQRVectorEnv``, ``LQRVecEnv``). Where the package differs
from the reference on purpose, the test says so and checks the package's answer.
"""

from __future__ import annotations

import copy
import functools
import pickle
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import TimeAwareObservation, TimeLimit
from gymnasium.wrappers.vector import (
    ClipReward,
    DictInfoToList,
    NormalizeObservation,
    NormalizeReward,
    RescaleAction,
)
from test_vector_env import assert_same

from advantage_updating import LinearQuadraticEnv, LQREnv, LQRVectorEnv

# 8-step episodes and a tight bound: short runs see truncations and terminations.
KW: dict[str, Any] = dict(dt=0.25, gamma=0.9, reward_noise_std=0.3, episode_time=2.0, x_bound=1.6)
N = 3
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


def sync_env(mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kw: Any) -> SyncVectorEnv:
    # functools.partial rather than a lambda, so that the SyncVectorEnv pickles.
    return SyncVectorEnv(
        [functools.partial(LQREnv, **{**KW, **kw}) for _ in range(N)], autoreset_mode=mode
    )


def fast_env(mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kw: Any) -> LQRVectorEnv:
    return LQRVectorEnv(N, autoreset_mode=mode, **{**KW, **kw})


GYM_SIDES = {"SyncVectorEnv(LQREnv)": sync_env, "LQRVectorEnv": fast_env}
gym_side = pytest.mark.parametrize("make", GYM_SIDES.values(), ids=GYM_SIDES.keys())


def actions(t: int) -> np.ndarray:
    return np.linspace(-1.0, 1.5, N, dtype=np.float32)[:, None] * np.float32((t % 5) - 1.5)


def step_all(env: gymnasium.vector.VectorEnv, steps: int, t0: int = 0) -> list[Any]:
    """``steps`` steps with fixed actions, resetting finished sub-environments in DISABLED
    mode as the caller must; every output."""
    out = []
    for t in range(t0, t0 + steps):
        o = env.step(actions(t))
        out.append(o)
        done = o[2] | o[3]
        if env.metadata["autoreset_mode"] == AutoresetMode.DISABLED and done.any():
            out.append(env.reset(options={"reset_mask": done.copy()}))
    return out


# -- gymnasium: tests/vector/ ---------------------------------------------------------------


@gym_side
def test_partial_reset_keeps_the_other_sub_environments(make: Callable[..., Any]) -> None:
    """test_vector_env.py::test_partial_reset: in DISABLED mode a masked reset resets the
    masked sub-environments (reproducing their seeded first observations) and leaves the
    others' observations as the last step left them."""
    env = make(AutoresetMode.DISABLED)
    first, _ = env.reset(seed=[0, 1, 2])
    for t in range(3):
        last, *_ = env.step(actions(t))
    obs, info = env.reset(seed=[0, 1, 0], options={"reset_mask": np.array([True, True, False])})
    np.testing.assert_array_equal(obs[:2], first[:2])
    np.testing.assert_array_equal(obs[2], last[2])
    assert info["_x"].tolist() == [True, True, False]


@gym_side
@pytest.mark.parametrize(
    ("mask", "error"),
    [
        (np.array([True]), ValueError),
        (np.array([True, True, False, False]), ValueError),
        (np.array([[True, True, True]]), ValueError),
        (np.array([1, 1, 0]), TypeError),
        (np.array([1.0, 1.0, 0.0]), TypeError),
        ([True, True, False], TypeError),
        (np.zeros(3, dtype=bool), ValueError),
    ],
)
def test_bad_reset_masks_are_refused(
    make: Callable[..., Any], mask: Any, error: type[Exception]
) -> None:
    """test_vector_env.py::test_partial_reset_failure: a reset mask must be a bool array of
    shape (num_envs,) with a True in it."""
    env = make(AutoresetMode.DISABLED)
    env.reset(seed=0)
    with pytest.raises(error, match="reset_mask"):
        env.reset(options={"reset_mask": mask})


def test_a_partial_first_reset_is_refused_with_a_clear_error() -> None:
    """test_vector_env.py::test_partial_reset_failure: a first reset with a mask fails.
    gymnasium 1.4's SyncVectorEnv fails inside numpy ("all input arrays must have the same
    shape", after resetting the masked sub-environments); LQRVectorEnv refuses it before
    resetting anything, naming the sub-environments never reset. Both then accept a full
    reset and agree."""
    mask = np.array([True, False, True])
    sync, fast = sync_env(AutoresetMode.DISABLED), fast_env(AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="same shape"):
        sync.reset(seed=0, options={"reset_mask": mask.copy()})
    with pytest.raises(ValueError, match=r"\[1\] have never been reset"):
        fast.reset(seed=0, options={"reset_mask": mask})
    assert_same(fast.reset(seed=0), sync.reset(seed=0))


@gym_side
def test_random_seeding_basics(make: Callable[..., Any]) -> None:
    """test_vector_env.py::test_random_seeding_basics: reset(seed=s) seeds sub-environment i
    with s + i, as ``np_random_seed`` reports, and an unseeded reset keeps the seeds."""
    env = make()
    env.reset(seed=42)
    assert env.np_random_seed == (42, 43, 44)
    env.reset(seed=None)
    assert env.np_random_seed == (42, 43, 44)
    env.reset(seed=[7, None, 9])
    assert env.np_random_seed == (7, 43, 9)
    assert env.get_attr("np_random_seed") == (7, 43, 9)


def test_an_unseeded_first_reset_reports_a_seed_that_replays_it() -> None:
    """An LQREnv's np_random_seed after an unseeded first reset is the entropy seed of its
    numpy generator, from which it draws its stream's seed: reset(seed=it) does not replay
    the episode. LQRVectorEnv reports the stream's own seed, which does."""
    env = fast_env()
    first, _ = env.reset()
    seeds = env.np_random_seed
    assert min(seeds) >= 0 and len(set(seeds)) == N
    np.testing.assert_array_equal(fast_env().reset(seed=list(seeds))[0], first)


@gym_side
def test_call_get_attr_and_set_attr(make: Callable[..., Any]) -> None:
    """test_sync_vector_env.py::test_call_sync_vector_env and ::test_set_attr_sync_vector_env:
    ``call``, ``get_attr`` and ``set_attr`` give one result per sub-environment, set one
    value per sub-environment from a list and one for all from a single value."""
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.call("render")
    assert isinstance(frames, tuple) and len(frames) == N
    assert all(f.shape == (64, 256, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # each sub-environment's own state
    assert env.call("dt") == (0.25,) * N  # a non-callable attribute is returned
    assert env.get_attr("state") == tuple(float(x) for x in env.call("get_wrapper_attr", "state"))
    assert env.get_attr("observation_space") == (env.single_observation_space,) * N
    env.set_attr("gravity", [9.81, 3.72, 8.87])
    assert env.get_attr("gravity") == (9.81, 3.72, 8.87)
    env.set_attr("gravity", 1.62)
    assert env.get_attr("gravity") == (1.62,) * N
    assert env.call("has_wrapper_attr", "gravity") == (True,) * N
    assert env.call("has_wrapper_attr", "no_such_attribute") == (False,) * N
    with pytest.raises(ValueError, match="length equal to the number of environments"):
        env.set_attr("gravity", [1.0, 2.0])
    with pytest.raises(AttributeError):
        env.get_attr("no_such_attribute")
    # The problem's parameters are read-only on an LQREnv (properties), and so here.
    with pytest.raises(AttributeError):
        env.set_attr("dt", 0.1)


@gym_side
def test_calling_reset_resets_each_sub_environment_alone(make: Callable[..., Any]) -> None:
    """SyncVectorEnv.call("reset", ...) is each sub-environment's own reset: its
    (observation, info), with the same seed for all."""
    env = make()
    env.reset(seed=5)
    out = env.call("reset", seed=11, options={"x0": 0.5})
    assert len(out) == N
    for obs, info in out:
        assert obs.dtype == np.float32 and obs.shape == (1,) and obs[0] == np.float32(0.5)
        assert info == {"x": 0.5}
    seeded = env.call("reset", seed=11)
    assert len({float(o[0]) for o, _ in seeded}) == 1  # one seed for every sub-environment
    assert_same(list(seeded), [LQREnv(**KW).reset(seed=11)] * N)


def test_a_called_reset_after_an_episode_ends_is_the_one_the_next_step_continues() -> None:
    """In NEXT_STEP mode a sub-environment whose episode just ended is reset by the next
    step. After call("reset", ...) SyncVectorEnv still does that autoreset, and so throws
    away the reset asked for (the step returns a fresh random state and reward 0).
    LQRVectorEnv steps on from the reset asked for, as each LQREnv alone would."""
    kw = {"reward_noise_std": 0.0, "x_bound": None}  # every episode ends at step 8
    a = np.ones((N, 1), dtype=np.float32)
    results = []
    for make in GYM_SIDES.values():
        env = make(**kw)
        env.reset(seed=0)
        for _ in range(8):
            *_, truncated, _ = env.step(np.zeros((N, 1), dtype=np.float32))
        assert truncated.all()
        env.call("reset", options={"x0": 0.5})
        results.append(env.step(a))
    single = LQREnv(**{**KW, **kw})
    single.reset(seed=0, options={"x0": 0.5})
    obs, reward, *_ = single.step(a[0])
    sync_out, fast_out = results
    assert (sync_out[1] == 0.0).all() and (sync_out[0] != obs).all()  # the reset discarded
    np.testing.assert_array_equal(fast_out[0], np.tile(obs, (N, 1)))
    np.testing.assert_array_equal(fast_out[1], np.full(N, reward))


def test_call_and_attributes_differ_from_the_reference_where_the_batch_is_one_object() -> None:
    """Deliberate differences of LQRVectorEnv's sub-environments from LQREnv objects: they
    step together (call("step") is refused), ``render_mode`` is one for all (set it for all
    or not at all), and the spaces are the batch's (read-only)."""
    env = fast_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="step together"):
        env.call("step", np.zeros(1, dtype=np.float32))
    with pytest.raises(ValueError, match="render_mode is shared"):
        env.set_attr("render_mode", ["rgb_array", None, None])
    env.set_attr("render_mode", "rgb_array")
    assert env.render_mode == "rgb_array" and len(env.render()) == N
    with pytest.raises(AttributeError, match="read-only"):
        env.set_attr("observation_space", env.single_observation_space)
    with pytest.raises(AttributeError, match="read-only"):
        env.set_attr("state", 0.0)


@gym_side
@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize(
    "clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))], ids=["deepcopy", "pickle"]
)
def test_a_copy_continues_bit_for_bit(
    make: Callable[..., Any], mode: AutoresetMode, clone: Callable[[Any], Any]
) -> None:
    """A vector env copied mid-run (episodes ended, in NEXT_STEP an autoreset pending)
    continues exactly as the original, and the original is unaffected."""
    env = make(mode)
    env.reset(seed=3)
    step_all(env, 7)
    twin = clone(env)
    assert_same(step_all(twin, 20, t0=7), step_all(env, 20, t0=7))


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_gymnasium_vector_wrappers_agree(mode: AutoresetMode) -> None:
    """gymnasium's vector wrappers (tests/wrappers/vector/) read observations, actions,
    rewards and episode ends from the vector env: the same numbers over both. The
    normalizing wrappers accept only NEXT_STEP autoresets."""
    sides = []
    for make in GYM_SIDES.values():
        env = DictInfoToList(
            ClipReward(RescaleAction(make(mode), np.float32(-2.0), np.float32(2.0)), -0.5, 0.0)
        )
        if mode == AutoresetMode.NEXT_STEP:
            env = NormalizeReward(NormalizeObservation(env), gamma=0.9)
        env.reset(seed=1)
        sides.append(step_all(env, 20))
    assert_same(sides[0], sides[1])


# -- gymnasium: TimeAwareObservation reads the step limit -----------------------------------


@pytest.mark.parametrize("dt", [0.25, 0.125])
def test_time_aware_observation_counts_steps_of_fixed_physical_time(dt: float) -> None:
    """TimeAwareObservation needs the step limit from ``spec.max_episode_steps`` (or a
    TimeLimit). The env gives ceil(episode_time / dt) there once dt is known, so that the
    time feature runs from 0 to 1 over the same 2 seconds at every dt."""
    for env in (
        TimeAwareObservation(LQREnv(**{**KW, "dt": dt}), normalize_time=True),
        TimeAwareObservation(
            gymnasium.make("advantage_updating/LQR-v0", **{**KW, "dt": dt}), normalize_time=True
        ),
    ):
        assert env.max_timesteps == round(2.0 / dt)
        obs, _ = env.reset(seed=0)
        times = [obs[-1]]
        truncated = False
        while not truncated:
            obs, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
            assert not terminated
            times.append(obs[-1])
        assert len(times) == round(2.0 / dt) + 1 and times[0] == 0.0 and times[-1] == 1.0
    # A step limit from make() (a TimeLimit) is the one the wrapper reads.
    limited = gymnasium.make("advantage_updating/LQR-v0", max_episode_steps=5, **KW)
    assert isinstance(limited, TimeLimit)
    assert TimeAwareObservation(limited).max_timesteps == 5


def test_the_readme_example_of_time_aware_observation() -> None:
    import gymnasium as gym

    # As README.md ("Wrappers that read the step limit") writes it.
    from gymnasium.wrappers import TimeAwareObservation

    env = TimeAwareObservation(gym.make("advantage_updating/LQR-v0", dt=0.1))  # max_timesteps 100
    vec = gym.make_vec(
        "advantage_updating/LQR-v0",
        num_envs=4,
        vectorization_mode="sync",
        wrappers=[TimeAwareObservation],
        dt=0.1,
    )
    assert env.max_timesteps == 100
    assert vec.get_attr("max_timesteps") == (100,) * 4
    assert vec.reset(seed=0)[0].shape == (4, 2)


def test_make_vec_with_time_aware_observation_matches_the_wrapped_envs() -> None:
    """gymnasium.make_vec(..., wrappers=[TimeAwareObservation]) builds SyncVectorEnv over
    the wrapped envs (wrappers need a sync or async vectorization; gymnasium refuses them for
    a vector entry point, and so for the default LQRVectorEnv)."""
    vec = gymnasium.make_vec(
        "advantage_updating/LQR-v0",
        num_envs=2,
        vectorization_mode="sync",
        wrappers=[TimeAwareObservation],
        **KW,
    )
    singles = [TimeAwareObservation(LQREnv(**KW)) for _ in range(2)]
    obs, _ = vec.reset(seed=4)
    np.testing.assert_array_equal(obs, [s.reset(seed=4 + i)[0] for i, s in enumerate(singles)])
    for t in range(10):
        a = actions(t)[:2]
        obs, *_ = vec.step(a)
        assert obs[:, -1].max() <= 8  # steps in the episode, never past the 8-step limit
    with pytest.raises(gymnasium.error.Error, match="wrappers"):
        gymnasium.make_vec("advantage_updating/LQR-v0", num_envs=2, wrappers=[TimeAwareObservation])


# -- stable-baselines3: tests/test_vec_envs.py ----------------------------------------------

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecEnv,
    VecFrameStack,
    VecNormalize,
)

from advantage_updating.sb3 import LQRVecEnv  # noqa: E402


def dummy(mode: AutoresetMode = AutoresetMode.SAME_STEP, **kw: Any) -> DummyVecEnv:
    kw = {**KW, **kw}
    return DummyVecEnv([lambda: LQREnv(**kw) for _ in range(N)])


def adapter(mode: AutoresetMode = AutoresetMode.SAME_STEP, **kw: Any) -> LQRVecEnv:
    return LQRVecEnv(LQRVectorEnv(N, autoreset_mode=mode, **{**KW, **kw}))


SB3_SIDES = {"DummyVecEnv(LQREnv)": dummy, "LQRVecEnv": adapter}
sb3_side = pytest.mark.parametrize("make", SB3_SIDES.values(), ids=SB3_SIDES.keys())


def sb3_steps(venv: VecEnv, steps: int, t0: int = 0) -> list[Any]:
    out = []
    for t in range(t0, t0 + steps):
        obs, reward, done, infos = venv.step(actions(t))
        for info in infos:
            info.get("episode", {}).pop("t", None)
        out.append((obs, reward, done, infos))
    return out


@sb3_side
@pytest.mark.parametrize("wrapper", [None, VecNormalize, VecFrameStack])
def test_custom_calls(make: Callable[..., Any], wrapper: type | None) -> None:
    """test_vec_envs.py::test_vecenv_custom_calls: seeding and render; env_method, get_attr
    and set_attr on all sub-environments, on one (an int), on a subset, and with negative
    indices, each acting on exactly those addressed (also through VecEnv wrappers)."""
    venv: VecEnv = make(render_mode="rgb_array")
    if wrapper is VecFrameStack:
        venv = VecFrameStack(venv, n_stack=2)
    elif wrapper is VecNormalize:
        venv = VecNormalize(venv)
    venv.seed(0)
    venv.reset()
    np.testing.assert_array_equal(venv.render(mode="rgb_array"), venv.render())
    with pytest.warns(UserWarning):
        venv.render(mode="something_else")
    assert venv.env_method("get_wrapper_attr", "dt") == [0.25] * N
    assert venv.env_method("get_wrapper_attr", "dt", indices=[0, 2]) == [0.25] * 2
    for i in range(N):
        assert venv.set_attr("current_step", i, indices=i) is None
    assert venv.get_attr("current_step") == [0, 1, 2]
    venv.set_attr("current_step", 42)
    assert venv.get_attr("current_step") == [42] * N
    venv.set_attr("current_step", 12, indices=[0, 1])
    assert venv.get_attr("current_step") == [12, 12, 42]
    assert venv.get_attr("current_step", indices=[0, 2]) == [12, 42]
    venv.set_attr("current_step", 7, indices=[0, -1])
    assert venv.get_attr("current_step") == [7, 12, 7]
    assert venv.get_attr("current_step", indices=[-1]) == [7]
    assert venv.env_method("set_wrapper_attr", "current_step", 5, indices=[1]) == [True]
    assert venv.get_attr("current_step") == [7, 5, 7]
    assert venv.has_attr("step_discount") and not venv.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")
    with pytest.raises(IndexError):
        venv.get_attr("dt", indices=[N])
    # The problem's parameters are read-only properties of LQREnv; shared, read-only here.
    with pytest.raises(AttributeError):
        venv.set_attr("dt", 0.1, indices=[0])
    venv.close()


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_env_method_reset_and_render_act_on_the_addressed_only(mode: AutoresetMode) -> None:
    """DummyVecEnv.env_method calls the method of each addressed sub-environment and of no
    other: resetting sub-environments 0 and 1 leaves 2 where it was, and stepping on gives
    the same numbers; render gives one frame per addressed sub-environment."""
    ours, ref = adapter(mode, render_mode="rgb_array"), dummy(render_mode="rgb_array")
    for venv in (ours, ref):
        venv.seed(3)
        venv.reset()
    assert_same(sb3_steps(ours, 5), sb3_steps(ref, 5))
    x2 = ref.get_attr("state", indices=2)
    assert ours.get_attr("state", indices=2) == x2
    out = ours.env_method("reset", options={"x0": 0.5}, indices=[0, 1])
    assert_same(out, ref.env_method("reset", options={"x0": 0.5}, indices=[0, 1]))
    assert ours.get_attr("state") == ref.get_attr("state") == [0.5, 0.5, x2[0]]
    assert_same(
        ours.env_method("reset", seed=7, indices=2), ref.env_method("reset", seed=7, indices=2)
    )
    frames = ours.env_method("render", indices=[0, 2])
    assert len(frames) == 2
    assert_same(frames, ref.env_method("render", indices=[0, 2]))
    assert not np.array_equal(frames[0], frames[1])
    assert_same(sb3_steps(ours, 12, t0=5), sb3_steps(ref, 12, t0=5))


@sb3_side
def test_env_is_wrapped(make: Callable[..., Any]) -> None:
    """test_vec_envs.py::test_vec_env_is_wrapped: one answer per addressed sub-environment.
    The package's sub-environments carry no gymnasium wrapper (the reference here wraps
    none either), so every answer is False."""
    venv = make()
    assert venv.env_is_wrapped(Monitor) == [False] * N
    assert venv.env_is_wrapped(Monitor, indices=[1, 2]) == [False] * 2
    assert VecFrameStack(venv, n_stack=2).env_is_wrapped(Monitor, indices=0) == [False]


@sb3_side
def test_seeding(make: Callable[..., Any]) -> None:
    """test_vec_envs.py::test_vec_seeding and ::test_backward_compat_seed: unseeded
    sub-environments draw different streams; seed(s) before reset() replays exactly."""
    venv = make()
    venv.seed()
    obs = venv.reset()
    _, rewards, _, _ = venv.step(actions(0))
    assert len(set(obs[:, 0].tolist())) == N and len(set(rewards.tolist())) == N
    venv.seed(3)
    first = venv.reset()
    venv.seed(3)
    np.testing.assert_array_equal(venv.reset(), first)


@sb3_side
def test_terminal_observation(make: Callable[..., Any]) -> None:
    """test_vec_envs.py::test_vecenv_terminal_obs: a step that ends an episode returns the
    next episode's first observation and the last one in info["terminal_observation"];
    other steps have no such key."""
    venv = make(x_bound=None)  # time limits only: every 8th step ends every episode
    venv.seed(0)
    prev = venv.reset()
    for t in range(1, 17):
        obs, _, done, infos = venv.step(np.zeros((N, 1), dtype=np.float32))
        assert done.tolist() == [t % 8 == 0] * N
        for i, info in enumerate(infos):
            if done[i]:
                np.testing.assert_array_equal(info["terminal_observation"], prev[i])
                assert info["TimeLimit.truncated"]
            else:
                assert "terminal_observation" not in info
                np.testing.assert_array_equal(obs[i], prev[i])  # u = 0 holds x
        prev = obs


def test_vec_frame_stack_and_normalize_agree() -> None:
    """The VecEnv wrappers of test_vecenv_custom_calls / test_vecenv_terminal_obs over both:
    the same numbers."""
    sides = []
    for make in SB3_SIDES.values():
        venv = VecNormalize(VecFrameStack(make(), n_stack=2), gamma=0.9)
        venv.seed(2)
        venv.reset()
        sides.append(sb3_steps(venv, 20))
    assert_same(sides[0], sides[1])


@sb3_side
@pytest.mark.parametrize(
    "clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))], ids=["deepcopy", "pickle"]
)
def test_a_copied_vec_env_continues_bit_for_bit(
    make: Callable[..., Any], clone: Callable[[Any], Any]
) -> None:
    """A VecEnv copied mid-run continues exactly as the original, and a copy made with a
    seed and options pending for the next reset() applies them as the original does."""
    venv = make()
    venv.seed(1)
    venv.reset()
    sb3_steps(venv, 6)
    twin = clone(venv)
    assert_same(sb3_steps(twin, 20, t0=6), sb3_steps(venv, 20, t0=6))
    venv.seed(5)
    venv.set_options([{"x0": 0.25}, {}, {}])
    twin = clone(venv)
    assert_same(twin.reset(), venv.reset())
    assert twin.reset_infos[0] == {"x": 0.25}
    assert_same(sb3_steps(twin, 10), sb3_steps(venv, 10))


def test_env_method_differs_from_the_reference_where_the_batch_is_one_object() -> None:
    """Deliberate differences of LQRVecEnv from DummyVecEnv: sub-environments step together
    (env_method("step") is refused), render_mode is shared (set for all or refused), and a
    method name must name a method (DummyVecEnv raises TypeError calling an attribute)."""
    venv = adapter()
    venv.seed(0)
    venv.reset()
    with pytest.raises(ValueError, match="step together"):
        venv.env_method("step", np.zeros(1, dtype=np.float32), indices=[0])
    with pytest.raises(ValueError, match="render_mode is shared"):
        venv.set_attr("render_mode", "rgb_array", indices=[0])
    with pytest.raises(ValueError, match="render_mode is shared"):
        venv.env_method("set_wrapper_attr", "render_mode", "rgb_array", indices=[1])
    with pytest.raises(TypeError):
        dummy().env_method("dt")
    with pytest.raises(TypeError, match="not a method"):
        venv.env_method("dt")


# -- restored state is checked as constructed state -----------------------------------------


def test_a_corrupt_pickle_is_refused_and_changes_nothing() -> None:
    """The core's saved state (x, steps, status, generators, threads) is checked before any
    of it is used: a state the batch cannot reach is a ValueError naming what is wrong, and
    the env it was to be restored into is unchanged."""
    env = fast_env()
    env.reset(seed=0)
    env.step(actions(0))
    x, steps, status, rng, threads = env._core.__getstate__()
    cases = [
        ((x[:-1], steps, status, rng, threads), "x has 23 bytes"),
        ((np.array([0.0, np.nan, 0.0]).tobytes(), steps, status, rng, threads), "finite"),
        ((x, steps, status, bytes(32) + rng[32:], threads), "all zeros"),
        ((x, steps, b"\x01\x01\x07", rng, threads), "status must be"),
        ((x, steps, status, rng, 0), "num_threads"),
    ]
    for state, match in cases:
        target = fast_env()
        target.reset(seed=9)
        before = target._core.__getstate__()
        with pytest.raises(ValueError, match=match):
            target._core.__setstate__(state)
        assert target._core.__getstate__() == before
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        restored = pickle.loads(pickle.dumps(env))
    assert restored._core.__getstate__() == env._core.__getstate__()


@pytest.mark.parametrize(
    "make",
    [
        lambda: LQREnv(dt=0.1),
        lambda: LinearQuadraticEnv("double_integrator", dt=0.1),
    ],
    ids=["LQREnv", "LinearQuadraticEnv"],
)
def test_a_corrupt_single_env_pickle_is_refused_and_changes_nothing(make: Callable) -> None:
    """The single envs' saved state (x, steps, generator) passes the checks stepping
    guarantees: finite x, steps within the episode's limit, a generator state that
    Xoshiro256++ can be in."""
    env = make()
    env.reset(seed=0)
    env.step(env.action_space.sample())
    x, steps, rng = env.unwrapped._core.__getstate__()
    nan = float("nan") if isinstance(x, float) else [float("nan")] * len(x)
    limit = env.unwrapped._core.max_episode_steps
    cases = [
        ((nan, steps, rng), "finite"),
        ((x, limit + 1, rng), "max_episode_steps"),
        ((x, steps, bytes(32)), "all zeros"),
    ]
    for state, match in cases:
        target = make()
        target.reset(seed=9)
        before = target.unwrapped._core.__getstate__()
        with pytest.raises(ValueError, match=match):
            target.unwrapped._core.__setstate__(state)
        assert target.unwrapped._core.__getstate__() == before
    restored = pickle.loads(pickle.dumps(env))
    assert restored.unwrapped._core.__getstate__() == env.unwrapped._core.__getstate__()
    assert np.array_equal(restored.step([0.5])[0], env.step([0.5])[0])
