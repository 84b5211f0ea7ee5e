"""LQRVectorEnv against its real peer: gymnasium's SyncVectorEnv over LQREnv.

Every comparison is exact (same float32 observations, float64 rewards, flags and info
dicts, including SAME_STEP's ``final_obs``/``final_info``), over whole episodes with
resets, truncations and terminations, with reward noise on.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from advantage_updating import LQREnv, LQRVectorEnv

# Short episodes (8 steps) and a tight bound, so that a 40-step run sees truncations,
# terminations and the resets after both.
KW: dict[str, Any] = dict(dt=0.25, gamma=0.9, reward_noise_std=0.3, episode_time=2.0, x_bound=1.6)
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


def assert_same(a: Any, b: Any, path: str = "") -> None:
    """Exact equality of gymnasium step data: arrays by dtype, shape and value."""
    if isinstance(a, tuple | list):
        assert type(a) is type(b) and len(a) == len(b), f"{path}: {a!r} != {b!r}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {set(a)} != {set(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert isinstance(b, np.ndarray) and b.dtype == object and a.shape == b.shape, path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x is None or y is None:
                assert x is None and y is None, f"{path}[{i}]"
            else:
                assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), f"{path}: {type(b)}"
        assert (a.dtype, a.shape) == (b.dtype, b.shape), (
            f"{path}: {a.dtype}{a.shape} {b.dtype}{b.shape}"
        )
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"


def pair(n: int, mode: AutoresetMode, **kw: Any) -> tuple[LQRVectorEnv, SyncVectorEnv]:
    kw = {**KW, **kw}
    fast = LQRVectorEnv(n, autoreset_mode=mode, **kw)
    sync = SyncVectorEnv([lambda: LQREnv(**kw) for _ in range(n)], autoreset_mode=mode)
    return fast, sync


def run_side_by_side(
    fast: gymnasium.vector.VectorEnv, sync: SyncVectorEnv, steps: int, seed: Any, rng_seed: int = 0
) -> dict[str, int]:
    """Steps both with the same random actions; counts the endings.

    The actions are biased upwards, and some lie outside [-1, 1], so that states leave the
    bound and clipping is exercised.
    """
    rng = np.random.default_rng(rng_seed)
    n = sync.num_envs
    assert_same(fast.reset(seed=seed), sync.reset(seed=seed), "reset")
    counts = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        actions = rng.uniform(-1.2, 2.0, size=(n, 1)).astype(np.float32)
        out_fast, out_sync = fast.step(actions), sync.step(actions)
        assert_same(out_fast, out_sync, f"step {t}")
        _, _, terminated, truncated, _ = out_sync
        counts["terminated"] += int(terminated.sum())
        counts["truncated"] += int(truncated.sum())
        done = terminated | truncated
        if sync.autoreset_mode == AutoresetMode.DISABLED and done.any():
            # The caller resets finished sub-environments itself.
            assert_same(
                fast.reset(options={"reset_mask": done.copy()}),
                sync.reset(options={"reset_mask": done.copy()}),
                f"masked reset {t}",
            )
    return counts


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_matches_sync_vector_env_over_whole_episodes(mode: AutoresetMode) -> None:
    fast, sync = pair(6, mode)
    counts = run_side_by_side(fast, sync, steps=40, seed=123)
    assert counts["terminated"] > 0 and counts["truncated"] > 0, counts
    # Reseeding replays, and an unseeded reset continues every stream.
    run_side_by_side(fast, sync, steps=12, seed=123)
    run_side_by_side(fast, sync, steps=12, seed=None, rng_seed=1)
    assert fast.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_seed_lists_and_options_match(mode: AutoresetMode) -> None:
    fast, sync = pair(4, mode)
    assert_same(fast.reset(seed=[5, 9, 2, 7]), sync.reset(seed=[5, 9, 2, 7]))
    run_side_by_side(fast, sync, steps=5, seed=[1, 2, 3, 4])
    # None entries continue their streams.
    assert_same(fast.reset(seed=[None, 8, None, 1]), sync.reset(seed=[None, 8, None, 1]))
    assert_same(fast.reset(options={"x0": 0.5}), sync.reset(options={"x0": 0.5}))
    mask = np.array([True, False, True, False])
    assert_same(
        fast.reset(seed=[3, 4, 5, 6], options={"reset_mask": mask, "x0": -0.25}),
        sync.reset(seed=[3, 4, 5, 6], options={"reset_mask": mask.copy(), "x0": -0.25}),
    )
    a = np.full((4, 1), 0.5, dtype=np.float32)
    for _ in range(7):  # within the 8-step episodes, for DISABLED
        assert_same(fast.step(a), sync.step(a))


def test_step_limit_matches_a_time_limit() -> None:
    # make(..., max_episode_steps=n) adds gymnasium's TimeLimit on top of the env's own.
    kw = {**KW, "episode_time": 10.0, "x_bound": None}
    fast = LQRVectorEnv(3, max_episode_steps=5, **kw)
    sync = SyncVectorEnv(
        [
            lambda: gymnasium.make("advantage_updating/LQR-v0", max_episode_steps=5, **kw)
            for _ in range(3)
        ]
    )
    counts = run_side_by_side(fast, sync, steps=20, seed=0)
    assert counts["truncated"] == 3 * 3  # episodes of 5 steps with a reset step between
    assert fast.single_observation_space == sync.single_observation_space


def test_large_batch_releases_the_gil_and_still_matches() -> None:
    # From 2048 sub-environments on, the core steps with the GIL released.
    fast, sync = pair(2100, AutoresetMode.NEXT_STEP)
    counts = run_side_by_side(fast, sync, steps=10, seed=7)
    assert counts["truncated"] > 0


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_two_threads_give_the_same_numbers(mode: AutoresetMode) -> None:
    # Large enough to be split (32,768 sub-environments per thread at least).
    n, kw = 2 * 32_768 + 100, {"reward_noise_std": 0.3, "episode_time": 0.3, "dt": 0.1}
    one = LQRVectorEnv(n, autoreset_mode=mode, **kw)
    two = LQRVectorEnv(n, autoreset_mode=mode, num_threads=2, **kw)
    assert two._core.num_threads == 2
    rng = np.random.default_rng(0)
    assert_same(one.reset(seed=5), two.reset(seed=5), "reset")
    for t in range(8):
        actions = rng.uniform(-1.2, 2.0, size=(n, 1)).astype(np.float32)
        out_one, out_two = one.step(actions), two.step(actions)
        assert_same(out_one, out_two, f"step {t}")
        done = out_one[2] | out_one[3]
        if mode == AutoresetMode.DISABLED and done.any():
            mask = {"reset_mask": done.copy()}
            assert_same(one.reset(options=mask), two.reset(options=mask), f"masked reset {t}")


def test_spaces_metadata_and_make_vec() -> None:
    env = gymnasium.make_vec("advantage_updating/LQR-v0", num_envs=1024, dt=0.1)
    assert isinstance(env, LQRVectorEnv)
    assert env.num_envs == 1024 and env.dt == 0.1
    single = LQREnv(dt=0.1)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space.shape == (1024, 1) and env.action_space.shape == (1024, 1)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.metadata["render_fps"] == single.metadata["render_fps"]
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.step_discount == single.step_discount
    assert env.solution.k1 == single.solution.k1
    same = gymnasium.make_vec(
        "advantage_updating/LQR-v0", num_envs=2, vectorization_mode="sync", dt=0.1
    )
    assert isinstance(same, SyncVectorEnv)
    assert_same(env.reset(seed=3)[0][:2], same.reset(seed=3)[0])
    same_step = gymnasium.make_vec(
        "advantage_updating/LQR-v0", num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP
    )
    assert same_step.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    env.close()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_gymnasium_episode_statistics_agree(mode: AutoresetMode) -> None:
    # gymnasium's own vector wrapper reads the autoreset mode and the episode boundaries.
    fast, sync = pair(4, mode)
    fast_stats, sync_stats = RecordEpisodeStatistics(fast), RecordEpisodeStatistics(sync)
    fast_stats.reset(seed=0)
    sync_stats.reset(seed=0)
    a = np.full((4, 1), 0.3, dtype=np.float32)
    for _ in range(30):
        out_fast, out_sync = fast_stats.step(a), sync_stats.step(a)
        for info in (out_fast[4], out_sync[4]):
            info.get("episode", {}).pop("t", None)  # wall-clock time
        assert_same(out_fast, out_sync)
    assert len(fast_stats.return_queue) > 0
    assert list(fast_stats.return_queue) == list(sync_stats.return_queue)


def test_every_call_returns_fresh_arrays() -> None:
    env = LQRVectorEnv(3, **KW)
    obs0, _ = env.reset(seed=0)
    a = np.zeros((3, 1), dtype=np.float32)
    obs1, r1, te1, tr1, info1 = env.step(a)
    obs2, r2, te2, tr2, info2 = env.step(a)
    for x, y in [(obs0, obs1), (obs1, obs2), (r1, r2), (te1, te2), (tr1, tr2)]:
        assert not np.shares_memory(x, y)
    assert not np.shares_memory(info1["x"], info2["x"])
    kept = obs2.copy()
    obs2[:] = 99.0
    r2[:] = 99.0
    env.step(a)
    np.testing.assert_array_equal(env.state.astype(np.float32), kept[:, 0])


def test_float64_and_integer_actions_equal_float32() -> None:
    outs = []
    for actions in [
        np.array([[0.5], [-1.0], [2.0]], dtype=np.float32),
        np.array([0.5, -1.0, 2.0]),
        [[0.5], [-1.0], [2.0]],
    ]:
        env = LQRVectorEnv(3, **KW)
        env.reset(seed=4)
        outs.append(env.step(actions))
    assert_same(outs[0], outs[1])
    assert_same(outs[0], outs[2])
    env = LQRVectorEnv(3, **KW)
    env.reset(seed=4)
    ints = env.step(np.array([1, -1, 2]))
    ref = LQRVectorEnv(3, **KW)
    ref.reset(seed=4)
    assert_same(ints, ref.step(np.array([1.0, -1.0, 1.0])))


def test_render_gives_the_single_envs_frames() -> None:
    env = LQRVectorEnv(2, render_mode="rgb_array", **KW)
    singles = [LQREnv(render_mode="rgb_array", **KW) for _ in range(2)]
    env.reset(seed=0)
    for i, s in enumerate(singles):
        s.reset(seed=i)
    frames = env.render()
    assert len(frames) == 2
    for f, s in zip(frames, singles, strict=True):
        np.testing.assert_array_equal(f, s.render())
    assert LQRVectorEnv(2).render() == (None, None)


def test_same_seed_same_numbers() -> None:
    def run() -> list[np.ndarray]:
        env = LQRVectorEnv(5, **KW)
        out = [env.reset(seed=11)[0]]
        for _ in range(20):
            out.append(env.step(np.full(5, 0.7))[1])
        return out

    for a, b in zip(run(), run(), strict=True):
        np.testing.assert_array_equal(a, b)


# -- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("actions", "error", "match"),
    [
        (np.zeros((3, 2), dtype=np.float32), ValueError, r"shape \(3, 1\) or \(3,\)"),
        (np.zeros((4, 1), dtype=np.float32), ValueError, r"got shape \(4, 1\)"),
        (np.zeros(()), ValueError, "shape"),
        (np.array([[0.0], [np.nan], [0.0]]), ValueError, "finite.*NaN at index 1"),
        (np.array([0.0, 0.0, np.inf], dtype=np.float32), ValueError, "finite.*index 2"),
        (np.array([True, False, True]), TypeError, "real number"),
        (np.array(["a", "b", "c"]), TypeError, "real number"),
        ([None, 1.0, 2.0], TypeError, "real number"),
    ],
)
def test_bad_actions_are_refused(actions: Any, error: type[Exception], match: str) -> None:
    env = LQRVectorEnv(3, **KW)
    env.reset(seed=0)
    before = env.state
    with pytest.raises(error, match=match):
        env.step(actions)
    np.testing.assert_array_equal(env.state, before)  # a refused step changes nothing


def test_stepping_without_reset_is_refused() -> None:
    env = LQRVectorEnv(2, **KW)
    with pytest.raises(ResetNeeded, match="never been reset"):
        env.step(np.zeros(2))
    # A first reset must reset every sub-environment: refused at the reset, not one call
    # later (gymnasium's SyncVectorEnv accepts it and returns zeros for the others).
    with pytest.raises(ValueError, match=r"\[1\] have never been reset"):
        env.reset(seed=0, options={"reset_mask": np.array([True, False])})
    # Resetting sub-environment 0 alone (its LQREnv.reset) leaves 1 to be reset.
    reset_0 = env.get_attr("reset")[0]
    reset_0(seed=0)
    with pytest.raises(ResetNeeded, match=r"\[1\]"):
        env.step(np.zeros(2))
    env.reset(seed=0, options={"reset_mask": np.array([False, True])})
    env.step(np.zeros(2))


def test_disabled_autoreset_refuses_finished_envs() -> None:
    env = LQRVectorEnv(2, autoreset_mode="Disabled", **KW)
    env.reset(seed=0, options={"x0": np.array([0.0, 1.5])})
    _, _, terminated, _, _ = env.step(np.array([0.0, 1.0]))
    assert terminated.tolist() == [False, True]
    with pytest.raises(ResetNeeded, match=r"\[1\].*reset_mask"):
        env.step(np.zeros(2))
    env.reset(options={"reset_mask": np.array([False, True])})
    env.step(np.zeros(2))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"seed": [1, 2]}, ValueError, "length must match num_envs=3"),
        ({"seed": -1}, ValueError, r"\[0, 2\*\*64\)"),
        ({"seed": 2**64 - 2}, ValueError, "seed \\+ num_envs - 1"),
        ({"seed": 1.5}, TypeError, "seed"),
        ({"seed": [1, 2.5, 3]}, TypeError, "seed"),
        ({"options": {"bogus": 1}}, ValueError, "unknown reset options"),
        ({"options": {"reset_mask": [True, False, True]}}, TypeError, "numpy array"),
        ({"options": {"reset_mask": np.ones(2, dtype=bool)}}, ValueError, "shape"),
        ({"options": {"reset_mask": np.ones(3)}}, TypeError, "dtype=np.bool_"),
        ({"options": {"reset_mask": np.zeros(3, dtype=bool)}}, ValueError, "at least one"),
        ({"options": {"x0": 5.0}}, ValueError, r"x0.*\[-x_bound, x_bound\]"),
        ({"options": {"x0": np.array([0.0, np.nan, 0.0])}}, ValueError, "finite"),
        ({"options": {"x0": np.zeros(2)}}, ValueError, "shape"),
        ({"options": {"x0": "a"}}, TypeError, "x0"),
    ],
)
def test_bad_reset_arguments_are_refused(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    env = LQRVectorEnv(3, **KW)
    ref = LQRVectorEnv(3, **KW)
    env.reset(seed=0)
    ref.reset(seed=0)
    with pytest.raises(error, match=match):
        env.reset(**kwargs)
    # A refused reset leaves the streams where they were.
    assert_same(env.reset(), ref.reset())


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"num_envs": 0}, ValueError, "num_envs"),
        ({"num_envs": 2.0}, TypeError, "num_envs"),
        ({"dt": 0.0}, ValueError, "dt"),
        ({"gamma": 1.5}, ValueError, "gamma"),
        ({"reward_noise_std": -1.0}, ValueError, "reward_noise_std"),
        ({"max_episode_steps": 0}, ValueError, "max_episode_steps"),
        ({"autoreset_mode": "sometimes"}, ValueError, "autoreset_mode"),
        ({"render_mode": "human"}, ValueError, "render_mode"),
        ({"init_range": 1.0}, TypeError, "init_range"),
        ({"num_threads": 0}, ValueError, "num_threads"),
        ({"num_threads": 1.5}, TypeError, "num_threads"),
    ],
)
def test_bad_construction_is_refused(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        LQRVectorEnv(**kwargs)
