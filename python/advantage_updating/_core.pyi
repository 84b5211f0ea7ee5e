"""Type stubs for the Rust extension (checked with ``python -m mypy.stubtest``)."""

from typing import Final, final, overload

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

__all__ = [
    "DT_MAX",
    "LQREnvCore",
    "LQRSolution",
    "LQRVectorEnvCore",
    "__version__",
    "discount_integrals",
    "lqr_step",
]

__version__: Final[str]
DT_MAX: Final[float]

_Float = float | np.floating
_ArrayLike = npt.ArrayLike
_F64Array = npt.NDArray[np.float64]

def discount_integrals(dt: float, gamma: float) -> tuple[float, float, float]:
    """I_k = Int_0^dt tau^k gamma^tau dtau for k = 0, 1, 2 (the integrals of eq. 18).

    Accurate to ~1e-15 relative for every dt in [0, DT_MAX] and gamma in (0, 1], including
    gamma = 1 and dt -> 0, where the closed forms cancel.
    """

@overload
def lqr_step(x: _Float, u: _Float, dt: float, gamma: float) -> tuple[float, float]: ...
@overload
def lqr_step(
    x: _ArrayLike, u: _ArrayLike, dt: float, gamma: float
) -> tuple[_F64Array, _F64Array]: ...

@final
class LQRSolution:
    """The exact optimal solution of the benchmark for one (dt, gamma) (eq. 20-23).

    pi*(x) = -k1 x, V*(x) = -k2 x^2, A*(x, u) = -k3 (k1 x + u)^2 and
    Q*(x, u) = V*(x) + dt A*(x, u). Exact while |k1 x| <= 1, where the action bound does not
    bind. dt = 0 gives the continuous-time solution.
    """

    def __new__(cls, dt: float, gamma: float) -> Self: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def k1(self) -> float: ...
    @property
    def k2(self) -> float: ...
    @property
    def k3(self) -> float: ...
    @overload
    def policy(self, x: _Float) -> float: ...
    @overload
    def policy(self, x: _ArrayLike) -> _F64Array: ...
    @overload
    def value(self, x: _Float) -> float: ...
    @overload
    def value(self, x: _ArrayLike) -> _F64Array: ...
    @overload
    def advantage(self, x: _Float, u: _Float) -> float: ...
    @overload
    def advantage(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array: ...
    @overload
    def q_value(self, x: _Float, u: _Float) -> float: ...
    @overload
    def q_value(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array: ...
    def __getnewargs__(self) -> tuple[float, float]: ...

@final
class LQREnvCore:
    """The state machine of one environment (used by ``LQREnv``)."""

    def __new__(
        cls,
        dt: float,
        gamma: float,
        reward_noise_std: float,
        init_low: float,
        init_high: float,
        episode_time: float | None,
        x_bound: float | None,
        seed: int,
    ) -> Self: ...
    def seed(self, seed: int) -> None: ...
    def reset(self, x0: float | None = None) -> float: ...
    def step(self, u: float) -> tuple[float, float, bool, bool]: ...
    @property
    def x(self) -> float: ...
    @property
    def steps(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def reward_noise_std(self) -> float: ...
    @property
    def init_range(self) -> tuple[float, float]: ...
    @property
    def episode_time(self) -> float | None: ...
    @property
    def max_episode_steps(self) -> int | None: ...
    @property
    def x_bound(self) -> float: ...
    @property
    def step_discount(self) -> float: ...
    def __getnewargs__(
        self,
    ) -> tuple[float, float, float, float, float, float | None, float, int]: ...
    def __getstate__(self) -> tuple[float, int, bytes]: ...
    def __setstate__(self, state: tuple[float, int, bytes]) -> None: ...

_F32Array = npt.NDArray[np.float32]
_BoolArray = npt.NDArray[np.bool_]

@final
class LQRVectorEnvCore:
    """The state machine of ``num_envs`` environments (used by ``LQRVectorEnv``)."""

    def __new__(
        cls,
        num_envs: int,
        dt: float,
        gamma: float,
        reward_noise_std: float,
        init_low: float,
        init_high: float,
        episode_time: float | None,
        x_bound: float | None,
        max_episode_steps: int | None,
        autoreset_mode: str,
        seed: int,
    ) -> Self: ...
    def seed(self, seeds: npt.NDArray[np.uint64], mask: _BoolArray) -> None: ...
    def reset(
        self, mask: _BoolArray | None = None, x0: _F64Array | None = None
    ) -> tuple[_F32Array, _F64Array]: ...
    def step(
        self, actions: _F32Array | _F64Array
    ) -> tuple[
        _F32Array,
        _F64Array,
        _F64Array,
        _BoolArray,
        _BoolArray,
        _F32Array | None,
        _F64Array | None,
    ]: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def autoreset_mode(self) -> str: ...
    @property
    def x(self) -> _F64Array: ...
    @property
    def steps(self) -> npt.NDArray[np.uint64]: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def reward_noise_std(self) -> float: ...
    @property
    def init_range(self) -> tuple[float, float]: ...
    @property
    def episode_time(self) -> float | None: ...
    @property
    def max_episode_steps(self) -> int | None: ...
    @property
    def x_bound(self) -> float: ...
    @property
    def obs_bound(self) -> float: ...
    @property
    def step_discount(self) -> float: ...
