"""The package's former module paths (before the rooms: ``advantage_updating.env``,
``.vector``, ``.lq_env``, ``.reproduce``, ``.lq``, ``.deep``, ``.meanfield``, and the
single-file ``.dau``, ``.experiments``, ``.sb3``, ``.wrappers``) still import, and pickles
that name them still load: environments pickled and a DAU model saved by the package as it
was then (``tests/data/old_paths``, made at commit 4448ee9), and class references by the
former paths written by hand."""

from __future__ import annotations

import importlib
import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import advantage_updating as au

DATA = Path(__file__).parent / "data" / "old_paths"

#: Each former module's __all__, as it was.
FORMER_ALL = {
    "env": ["LQREnv"],
    "vector": ["LQRVectorEnv"],
    "lq_env": ["LinearQuadraticEnv", "LinearQuadraticVectorEnv"],
    "sb3": ["DAU", "LQRVecEnv", "make_vec_env"],
    "wrappers": ["TimeStep"],
    "experiments": [
        "ALGORITHMS",
        "COARSE_RATES",
        "COLUMNS",
        "Case",
        "LQ_COLUMNS",
        "LQ_SYSTEMS",
        "MAXIMIZERS",
        "RateSearch",
        "Rates",
        "default_max_steps",
        "figure1",
        "figure1_cases",
        "figure2",
        "figure2_cases",
        "format_trials",
        "lq_system",
        "make_learner",
        "parse_trials",
        "read_csv",
        "run_cases",
        "search_learning_rate",
        "steps_to_learn",
        "write_csv",
    ],
    "meanfield": [
        "Stability",
        "expected_update",
        "fixed_point",
        "jacobian",
        "matrix_of",
        "optimal_weights",
        "stability",
        "weights_of",
    ],
    "dau": [
        "CnnPolicy",
        "DAU",
        "DAUPolicy",
        "MlpPolicy",
        "MultiInputPolicy",
        "OrnsteinUhlenbeckNoise",
        "update_schedule",
    ],
    "reproduce": ["PRESETS", "Preset", "figure2_dts", "prepare_output", "report", "reproduce"],
    "lq": [
        "LQPreset",
        "OUTPUTS",
        "PRESETS",
        "STABILITY_COLUMNS",
        "figure2_cases",
        "report",
        "run_preset",
        "stability_rows",
    ],
    "deep": [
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
    ],
}

#: Where each former module's code lives now.
NOW = {
    "env": "envs",
    "vector": "envs",
    "lq_env": "envs",
    "sb3": "sb3",
    "wrappers": "envs",
    "experiments": "experiments",
    "meanfield": "experiments.meanfield",
    "dau": "dau",
    "reproduce": "experiments.reproduce",
    "lq": "experiments.lq",
    "deep": "experiments.deep",
}

#: Beyond FORMER_ALL, what pickles may name by a former path: (former module, name, module
#: now). SB3 saves pickle DAU's schedules by reference.
FORMER_CLASSES = [
    ("dau", "_PerStep", "dau.timing"),
    ("dau", "_Scaled", "dau.timing"),
    ("dau", "ValueNetwork", "dau.policies"),
    ("dau", "AdvantageNetwork", "dau.policies"),
    ("dau", "Critic", "dau.policies"),
    ("lq_env", "make_system", "envs.systems"),
    ("env", "ENV_ID", "envs"),
]


@pytest.mark.parametrize("former", sorted(FORMER_ALL))
def test_a_former_module_still_imports_with_its_names(former: str) -> None:
    module = importlib.import_module(f"advantage_updating.{former}")
    now = importlib.import_module(f"advantage_updating.{NOW[former]}")
    for name in FORMER_ALL[former]:
        assert getattr(module, name) is getattr(now, name), f"{former}.{name}"
    assert set(FORMER_ALL[former]) <= set(module.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        module.nothing_here  # noqa: B018


def test_from_the_package_import_a_former_module() -> None:
    from advantage_updating import deep, lq, meanfield, reproduce

    assert deep.sweep is importlib.import_module("advantage_updating.experiments.deep").sweep
    assert lq.run_preset and meanfield.stability and reproduce.reproduce


def test_importing_the_package_loads_no_former_module_nor_torch() -> None:
    code = (
        "import sys, advantage_updating\n"
        "import advantage_updating.env, advantage_updating.lq_env, advantage_updating.meanfield\n"
        "loaded = [m for m in ('torch', 'stable_baselines3', 'advantage_updating.dau',\n"
        "    'advantage_updating.experiments.deep', 'advantage_updating.experiments.lq')\n"
        "    if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _global(module: str, name: str, protocol: int) -> bytes:
    """A pickle of the class (or object) ``module.name`` by reference, written by hand."""
    if protocol == 0:
        return f"c{module}\n{name}\n.".encode()
    m, n = module.encode(), name.encode()
    # protocol 4: SHORT_BINUNICODE module, SHORT_BINUNICODE name, STACK_GLOBAL, STOP
    return b"\x80\x04\x8c" + bytes([len(m)]) + m + b"\x8c" + bytes([len(n)]) + n + b"\x93."


@pytest.mark.parametrize("protocol", [0, 4])
def test_a_pickle_naming_a_former_path_loads(protocol: int) -> None:
    names = [(f, n, NOW[f]) for f, ns in FORMER_ALL.items() for n in ns] + FORMER_CLASSES
    for former, name, home in names:
        loaded = pickle.loads(_global(f"advantage_updating.{former}", name, protocol))
        now = importlib.import_module(f"advantage_updating.{home}")
        assert loaded is getattr(now, name), (former, name)


def _step(env: object) -> tuple[np.ndarray, np.ndarray]:
    space = env.single_action_space if hasattr(env, "num_envs") else env.action_space  # type: ignore[attr-defined]
    shape = ((env.num_envs,) if hasattr(env, "num_envs") else ()) + space.shape  # type: ignore[attr-defined]
    dtype = np.float64 if hasattr(env, "num_envs") else np.float32
    obs, reward = env.step(np.full(shape, 0.5, dtype))[:2]  # type: ignore[attr-defined]
    return np.asarray(obs, np.float64), np.asarray(reward)


@pytest.mark.parametrize(
    "cls", ["LQREnv", "LQRVectorEnv", "LinearQuadraticEnv", "LinearQuadraticVectorEnv"]
)
def test_an_environment_pickled_before_the_rooms_loads_and_steps_on_as_then(cls: str) -> None:
    raw = (DATA / f"{cls}.pkl").read_bytes()
    former = {"LQREnv": b"env", "LQRVectorEnv": b"vector"}.get(cls, b"lq_env")
    former = b"advantage_updating." + former
    assert former + b"\n" + cls.encode() in raw  # the pickle names the former module
    env = pickle.loads(raw)
    assert type(env) is getattr(au, cls)
    expected = json.loads((DATA / "expected.json").read_text())[cls]
    obs, reward = _step(env)
    assert obs.tolist() == expected["obs"] and reward.tolist() == expected["reward"]
    # pickled again, it names the rooms and loads
    again = pickle.dumps(env, protocol=2)
    assert b"advantage_updating.envs." in again and former + b"\n" not in again
    assert np.asarray(pickle.loads(again).state).tolist() == np.asarray(env.state).tolist()


def test_new_pickles_name_the_rooms() -> None:
    from advantage_updating.sb3 import DAU, LQRVecEnv
    from advantage_updating.wrappers import TimeStep

    assert au.LQREnv.__module__ == "advantage_updating.envs.single"
    assert au.LQRVectorEnv.__module__ == "advantage_updating.envs.vector"
    assert TimeStep.__module__ == "advantage_updating.envs.wrappers"
    assert LQRVecEnv.__module__ == "advantage_updating.envs.sb3"
    assert DAU.__module__ == "advantage_updating.dau.algorithm"
    for env in (au.LQREnv(), au.LinearQuadraticVectorEnv(2)):
        raw = pickle.dumps(env)
        assert b"advantage_updating.envs." in raw
        assert type(pickle.loads(raw)) is type(env)


def test_a_dau_model_saved_before_the_rooms_loads_and_acts_as_then() -> None:
    pytest.importorskip("stable_baselines3")
    from advantage_updating.dau import DAUPolicy, OrnsteinUhlenbeckNoise, _PerStep
    from advantage_updating.sb3 import DAU

    with (DATA / "DAU.zip").open("rb") as f:
        model = DAU.load(f, device="cpu")
    assert isinstance(model.policy, DAUPolicy)
    assert isinstance(model.lr_schedule, _PerStep)
    assert isinstance(model.action_noise, OrnsteinUhlenbeckNoise)
    action = model.predict(np.array([0.5], np.float32), deterministic=True)[0]
    np.testing.assert_allclose(action, [0.011628985404968262], rtol=1e-5)


def test_the_registered_envs_and_a_spec_with_a_former_entry_point() -> None:
    import gymnasium
    from gymnasium.envs.registration import EnvSpec

    for env_id, cls in (
        ("advantage_updating/LQR-v0", au.LQREnv),
        ("advantage_updating/LinearQuadratic-v0", au.LinearQuadraticEnv),
    ):
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == f"advantage_updating.envs:{cls.__name__}"
        assert type(gymnasium.make(env_id).unwrapped) is cls
    assert au.LQREnv().spec.entry_point == "advantage_updating.envs:LQREnv"
    # a spec saved with the entry point of the time (an env's spec, pickled)
    old = EnvSpec("Former-v0", entry_point="advantage_updating.env:LQREnv", kwargs={"dt": 0.1})
    assert type(gymnasium.make(old).unwrapped) is au.LQREnv
    venv = gymnasium.make_vec(
        EnvSpec(
            "FormerVec-v0",
            entry_point="advantage_updating.env:LQREnv",
            vector_entry_point="advantage_updating.vector:LQRVectorEnv",
        ),
        num_envs=2,
        vectorization_mode="vector_entry_point",
    )
    assert type(venv.unwrapped) is au.LQRVectorEnv
