"""Type stubs for the Rust extension (checked with ``python -m mypy.stubtest``)."""

from typing import Any, Final, Literal, final, overload

import numpy as np
import numpy.typing as npt

__all__ = [
    "DT_MAX",
    "LQ_MAX_DIM",
    "AdvantageLearning",
    "AdvantageUpdating",
    "LQREnvCore",
    "LQRSolution",
    "LQRVectorEnvCore",
    "LearnResult",
    "LinearQuadratic",
    "LinearQuadraticEnvCore",
    "LinearQuadraticVectorEnvCore",
    "QLearning",
    "__version__",
    "discount_integrals",
    "lqr_step",
]

__version__: Final[str]
DT_MAX: Final[float]
LQ_MAX_DIM: Final[int]

_Float = float | np.floating
_ArrayLike = npt.ArrayLike
_F64Array = npt.NDArray[np.float64]
_Maximizer = Literal["box", "linear"]
_Method = Literal["direct", "residual", "residual_gradient"]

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

    def __new__(cls, dt: float, gamma: float) -> LQRSolution: ...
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
class LinearQuadratic:
    """A linear system with a quadratic reward, sampled every ``dt`` seconds.

    dx/dt = A x + B u, r(x, u) = -(x'Qx + 2 x'Nu + u'Ru), x in R^n, u in R^m, the action
    held over each step (zero-order hold), rewards discounted by ``gamma`` per second. Holds
    the exact one-step map x' = Ad x + Bd u, the exact discounted reward of one step
    R_dt(x, u) = -z'Wz, z = (x, u) (eq. 18 in n dimensions), and the exact optimal solution
    pi*(x) = -Kx, V*(x) = -x'Px, A*(x, u) = -(u + Kx)'S(u + Kx), Q*(x, u) = V*(x) + dt A*(x, u)
    (eq. 20-23: K, P, S are k1, k2, k3 of the 1-D system). dt = 0 is continuous time.
    Batched methods take x of shape (..., n) and u of shape (..., m), broadcast together.
    """

    def __new__(
        cls,
        A: _ArrayLike,
        B: _ArrayLike,
        Q: _ArrayLike,
        R: _ArrayLike,
        N: _ArrayLike | None = None,
        dt: float = 0.03,
        gamma: float = 0.9,
    ) -> LinearQuadratic: ...
    @staticmethod
    def preset(
        name: str,
        *,
        dt: float = 0.03,
        gamma: float = 0.9,
        n_states: int | None = None,
        n_actions: int | None = None,
        seed: int = 0,
    ) -> LinearQuadratic:
        """``"paper"``, ``"double_integrator"`` or ``"random"`` (needs n_states, n_actions)."""
    @property
    def n_states(self) -> int: ...
    @property
    def n_actions(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def step_discount(self) -> float: ...
    @property
    def A(self) -> _F64Array: ...
    @property
    def B(self) -> _F64Array: ...
    @property
    def Q(self) -> _F64Array: ...
    @property
    def R(self) -> _F64Array: ...
    @property
    def N(self) -> _F64Array: ...
    @property
    def Ad(self) -> _F64Array: ...
    @property
    def Bd(self) -> _F64Array: ...
    @property
    def reward_matrix(self) -> _F64Array: ...
    @property
    def reward_rate_matrix(self) -> _F64Array: ...
    @property
    def K(self) -> _F64Array: ...
    @property
    def P(self) -> _F64Array: ...
    @property
    def S(self) -> _F64Array: ...
    @property
    def advantage_matrix(self) -> _F64Array: ...
    @property
    def q_matrix(self) -> _F64Array: ...
    def step(self, x: _ArrayLike, u: _ArrayLike) -> tuple[_F64Array, _F64Array | float]: ...
    def reward(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array | float: ...
    def policy(self, x: _ArrayLike) -> _F64Array: ...
    def value(self, x: _ArrayLike) -> _F64Array | float: ...
    def advantage(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array | float: ...
    def q_value(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array | float: ...
    def __getnewargs__(
        self,
    ) -> tuple[_F64Array, _F64Array, _F64Array, _F64Array, _F64Array, float, float]: ...
    def __reduce__(
        self,
    ) -> tuple[
        type[LinearQuadratic],
        tuple[_F64Array, _F64Array, _F64Array, _F64Array, _F64Array, float, float],
    ]:
        """Pickling by constructor arguments, for every pickle protocol."""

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
    ) -> LQREnvCore: ...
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

@final
class LearnResult:
    """What one call of ``learn`` did."""

    def __new__(
        cls, steps: int, learned: bool, policy_error: float, diverged: bool, n_diverged: int
    ) -> LearnResult: ...
    @property
    def steps(self) -> int:
        """Time steps run in this call; when the criterion was met, the step at which it was."""
    @property
    def learned(self) -> bool:
        """Whether ``tol`` was given and met: mean |k_hat - k1| over all systems < tol."""
    @property
    def policy_error(self) -> float:
        """Mean |k_hat - k1| over all systems at the end; +inf once a system has diverged
        (never NaN)."""
    @property
    def diverged(self) -> bool:
        """Whether any system has diverged."""
    @property
    def n_diverged(self) -> int:
        """How many systems have diverged."""
    def __getnewargs__(self) -> tuple[int, bool, float, bool, int]: ...

@final
class AdvantageUpdating:
    """``n_systems`` independent advantage-updating learners (Baird 1994, eq. 10-14), of the
    paper's 1-D system or, with ``system=``, of any ``LinearQuadratic`` one.

    On the paper's system (the default), each learner has V(x) = w1 x^2 and
    A(x, u) = w2 x^2 + w3 x u + w4 u^2, weights initialised uniform in [-1e-4, 1e-4]; a
    ``QLearning`` with the same ``seed`` starts from the same A weights and sees the same
    states, exploration coins, exploratory actions and noise.

    ``learn`` runs the paper's protocol, every system at once, one time step after another:
    draw x uniform in [-1, 1]; with probability ``explore_prob`` a uniform action in
    [-1, 1], else the greedy one; apply the learning update (11 and 12, or 14 and 12 at
    dt = 0) to the exact transition and reinforcement (plus Gaussian noise of std
    ``reward_noise_std``, added to R_dt, or to the rate r at dt = 0), then
    ``normalizations_per_step`` normalizing updates (13), each at a fresh uniform state with a
    uniform action.

    ``maximizer`` is the reading of the paper's greedy action (it says both "when
    calculating the maximum A or Q value in a given state, only actions in this range were
    considered" and "the policy of each system was a linear function"): ``"box"``, the true
    maximum of the quadratic over u in [-1, 1] (for w4 >= 0 an end point, bang-bang, with
    the tie w3 x = 0 going to u = +1); ``"linear"``, the linear policy's action
    u = clip(-w3 x / (2 w4), -1, 1) = clip(-k_hat x) for every sign of w4 (at w4 = 0 the
    end point -sign(k_hat x), and u = 0 where k_hat x is undefined), with the "maximum" of
    eq. 10 and 12-13 (A_ref) the quadratic there. The greedy half of the behaviour, ``act``,
    A_ref and ``advantage_ref`` all follow it. The readings agree wherever w4 < 0 and the
    vertex lies in [-1, 1].

    ``dt = 0`` is continuous time: update 14 replaces 11, with dV/dt = V'(x) u.

    Default rates: one rate for the three updates, as in the paper, from a scan at
    dt = 0.03, gamma = 0.9 with 100 systems (rates 0.05 to 2, three seeds, time steps until
    mean |k_hat - k1| < 0.01): the largest one-significant-digit rate at least a factor 2
    below the smallest rate that diverged. 0.3 learned in ~265 steps (also at dt = 0, 0.1,
    0.3), 0.5 in ~190, and 0.7 diverged.

    Divergence: the paper has no divergence rule, and by default (``divergence_bound=None``)
    a system diverges only when an update leaves a weight non-finite, which cannot come back;
    large excursions that return are left alone. A ``divergence_bound`` > 0 also marks a
    weight beyond it in magnitude. The update that diverged is undone, and the system is
    frozen and marked in ``diverged``; it counts as +inf in ``policy_error``, the mean over
    all systems, so ``learn(tol=...)`` then stops: the criterion can no longer be met.

    Randomness: system i's numbers depend on ``seed`` and i only (separate Xoshiro256++
    streams), so results are the same bit for bit whatever the thread count or chunking.
    Each time step takes one 64-bit output for x (its high 32 bits) and the exploration coin
    and action (its low 32 bits: the coin is k < ceil(explore_prob 2^32), the action
    2 k / ceil(explore_prob 2^32) - 1), and one output per normalizing update for its state
    and action: uniform on 2^32 levels, finer than a float32 uniform's 2^24, for half the
    generator work of one output per number.

    With ``system=LinearQuadratic(...)`` (n states, m actions) the same algorithm learns that
    system, in kernels of their own: V(x) = x'Wv x and A(x, u) = z'Wa z with z = (x, u),
    every weight of the symmetric matrices (the features z_i z_j, i <= j: the paper's w1..w4
    when n = m = 1) learned by updates 11 (14 at dt = 0), 12 and 13; x uniform in
    [-1, 1]^n, actions uniform in [-1, 1]^m on exploring steps; the greedy action the linear
    reading u = clip(-Wa_uu^-1 Wa_ux x) to [-1, 1]^m by default (``"box"``, the true maximum,
    for m = 1 only); the criterion the mean over systems of ||K_hat - K||_F with
    K_hat = Wa_uu^-1 Wa_ux. Then dt and gamma are the system's (pass None), there is no
    ``divergence_bound`` (the paper's rule only), batched arguments hold one row per system
    (x: (n_systems, n), u: (n_systems, m), reward: (n_systems,)), ``act`` returns
    (n_systems, m) and ``policy_gains`` (n_systems, m, n), and the 1-D-only attributes
    (w1..w4, k1) raise AttributeError: use ``value_matrices``, ``advantage_matrices`` and
    ``system.K``. Its random streams are its own (one 64-bit output per number), so with
    n = m = 1 it does the 1-D kernels' arithmetic on other random numbers.
    """

    def __new__(
        cls,
        n_systems: int = 100,
        dt: float | None = None,
        gamma: float | None = None,
        alpha: float = 0.3,
        beta: float = 0.3,
        omega: float = 0.3,
        reward_noise_std: float = 0.0,
        explore_prob: float = 0.5,
        normalizations_per_step: int = 1,
        seed: int = 0,
        maximizer: _Maximizer | None = None,
        divergence_bound: float | None = None,
        *,
        system: LinearQuadratic | None = None,
        method: _Method = "direct",
        phi: float | Literal["auto"] | None = None,
        mu: float = 0.1,
        trace: float = 0.01,
    ) -> AdvantageUpdating:
        """``dt=None`` and ``gamma=None`` are the paper's 0.03 and 0.9 (with ``system``, the
        system's: they must then be None); ``maximizer=None`` is ``"box"`` on the paper's
        system and ``"linear"`` with ``system``.

        ``method`` (with ``system`` only; the paper's 1-D learners are ``"direct"``, pass
        ``system=LinearQuadratic.preset("paper")`` for the others): Baird's residual
        algorithms (1995, sections 2-5). With delta the residual of update 11 (14),
        delta = A_ref_old(x) + td - A(x, u), td = [R + g V(x') - V(x)] / dt, and features
        phi(z) = (z_i z_j), psi(x) = (x_i x_j):

        - ``"direct"``: the paper's updates 11/14, 12 and 13, bit for bit;
        - ``"residual_gradient"``: gradient descent on delta^2 / 2 over every weight:
          wa += alpha delta (phi(x, u) - phi(x, u*(x))), wv += -beta delta grad_wv td
          (update 12's direct term is absent); normalization 13 descends A_ref(xn)^2 / 2:
          wa += -omega A_ref(xn) phi(xn, u*(xn));
        - ``"residual"``: the mix (1 - phi) direct + phi residual gradient of each update,
          both whole changes from the same weights (update 12's direct change the one the
          direct A step makes), phi in [0, 1] fixed, or ``"auto"`` (the default with
          ``"residual"``): per system, traces t_d, t_rg of the direct and residual-gradient
          changes (t <- (1 - trace) t + trace dw, ``trace`` in (0, 1]) give phi0 = 0 if
          t_d . t_rg >= 0, else t_d . t_rg / (t_d . t_rg - t_rg . t_rg), and
          phi = min(1, phi0 + ``mu``), ``mu`` in [0, 1] (Baird 1995, section 5); ``mu`` and
          ``trace`` are used with "auto" only.

        Gradients of the maximum A_ref are taken at the greedy action held fixed (Danskin):
        exact wherever the maximizer is unique and unclipped or (m = 1) clipped at a bound.
        One sample gives an unbiased residual gradient here: the transition is deterministic
        given (x, u), so grad delta depends on (x, u, x') only, and the reward noise adds to
        delta with zero mean, independently of (x, u); no second next state is needed."""
    def learn(
        self, max_steps: int, tol: float | None = None, threads: int | None = None
    ) -> LearnResult:
        """Runs up to ``max_steps`` time steps of the protocol for every system.

        With ``tol``, stops right after the first time step after which mean |k_hat - k1| <
        ``tol`` (learned), or at which a system diverged (the criterion can then never be
        met). Releases the GIL; Ctrl-C raises KeyboardInterrupt within a fraction of a second
        at every size (the work between two checks is bounded by time), and the learner then
        holds the state after a whole number of time steps (``steps_taken``): a time step
        the interrupt fell into is undone. ValueError if
        ``max_steps`` more steps would overflow ``steps_taken``.

        ``threads``: how many threads share the systems (contiguous blocks of 64 systems
        each); None uses every core when the call's work is large enough to gain (about
        1e6 system-updates of the 1-D kernel), 1 forces one. The result is the same bits
        for every count. The n-dimensional scalar loop (n > 4 or m > 2) runs on one thread.
        ValueError unless None or an integer in [1, 1024] (TypeError for a non-integer).
        """
    def update(
        self,
        x: _ArrayLike,
        u: _ArrayLike,
        reward: _ArrayLike,
        x_next: _ArrayLike | None = None,
    ) -> None:
        """One learning update (11 and 12, or 14 and 12) and ``normalizations_per_step``
        normalizing updates (13, at uniform states and actions from each system's stream)
        for every system, from transitions of shape (n_systems,).

        ``reward`` is R_dt for dt > 0 (as ``LQREnv`` returns it) and the rate r(x, u) at
        dt = 0, where ``x_next`` must be None. ``u`` must lie in [-1, 1].
        """
    def normalize(self, x: _ArrayLike, u: _ArrayLike) -> None:
        """One normalizing update (13) for every system at the given states and actions."""
    def act(self, x: _ArrayLike, explore: bool = False) -> _F64Array:
        """Each system's greedy action at its ``x`` under ``maximizer`` (argmax of A over
        [-1, 1], or the linear policy's clipped action); with ``explore``, a uniform action
        with probability ``explore_prob`` instead. With ``system`` and the linear reading,
        where Wa_uu is singular a component of -Wa_uu^-1 Wa_ux x that is infinite is clipped
        to its end point and one that is undefined (0/0) is 0: never NaN."""
    def value(self, x: _ArrayLike) -> _F64Array:
        """V(x) = w1 x^2 (x'Wv x) for every system."""
    def advantage(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array:
        """A(x, u) for every system."""
    def advantage_ref(self, x: _ArrayLike) -> _F64Array:
        """A_ref(x) (eq. 10) for every system: A at the greedy action under ``maximizer``
        (the max over u in [-1, 1] for ``"box"``)."""
    @property
    def policy_gains(self) -> _F64Array:
        """k_hat = w3 / (2 w4) for every system (the policy u = -k_hat x): (n_systems,); with
        ``system``, K_hat = Wa_uu^-1 Wa_ux, (n_systems, m, n), an entry that a singular
        Wa_uu leaves undefined (0/0) being 0, as the greedy action's component is."""
    @property
    def policy_error(self) -> float:
        """Mean |k_hat - k1| over all systems (the paper's criterion); +inf if a system has
        diverged or some k_hat is infinite or undefined (w4 = 0); never NaN. With ``system``,
        the mean ||K_hat - K||_F over the systems that have not diverged."""
    @property
    def steps_taken(self) -> int: ...
    @property
    def diverged(self) -> npt.NDArray[np.bool_]: ...
    @property
    def divergence_bound(self) -> float | None:
        """The explicit bound on |w| that marks divergence, or None (the paper's rule:
        only non-finite weights)."""
    @property
    def maximizer(self) -> _Maximizer:
        """The reading of the greedy action: "box" or "linear"."""
    @property
    def k1(self) -> float:
        """The exact optimal gain for (dt, gamma) (the paper's system only)."""
    @property
    def system(self) -> LinearQuadratic | None:
        """The ``LinearQuadratic`` system learned, or None for the paper's built-in one."""
    @property
    def n_systems(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def omega(self) -> float: ...
    @property
    def reward_noise_std(self) -> float: ...
    @property
    def explore_prob(self) -> float: ...
    @property
    def normalizations_per_step(self) -> int: ...
    @property
    def method(self) -> _Method:
        """The update's form: "direct" (the paper's), "residual" or "residual_gradient"."""
    @property
    def phi(self) -> float | Literal["auto"] | None:
        """The residual mix: the fixed phi or "auto" (``method="residual"``), 1.0
        (``"residual_gradient"``), None (``"direct"``)."""
    @property
    def mu(self) -> float | None:
        """The margin added to phi0 with ``phi="auto"``, else None."""
    @property
    def trace(self) -> float | None:
        """The traces' rate with ``phi="auto"``, else None."""
    @property
    def phi_auto(self) -> _F64Array | None:
        """With ``phi="auto"``: each system's phi of its last step (0.0 before the
        first), (n_systems,); else None. The traces are part of the pickled state."""
    @property
    def seed(self) -> int: ...
    @property
    def w1(self) -> _F64Array: ...
    @w1.setter
    def w1(self, value: _ArrayLike) -> None: ...
    @property
    def w2(self) -> _F64Array: ...
    @w2.setter
    def w2(self, value: _ArrayLike) -> None: ...
    @property
    def w3(self) -> _F64Array: ...
    @w3.setter
    def w3(self, value: _ArrayLike) -> None: ...
    @property
    def w4(self) -> _F64Array: ...
    @w4.setter
    def w4(self, value: _ArrayLike) -> None: ...
    @property
    def value_matrices(self) -> npt.NDArray[np.float64]:
        """Wv of every system, V(x) = x'Wv x: (n_systems, n, n), (n_systems, 1, 1) holding w1
        on the paper's system. Settable: finite matrices, each symmetric to 1e-10 times its
        largest entry (ValueError otherwise), within any divergence bound, all or nothing;
        the weights kept are those of the quadratic form."""
    @value_matrices.setter
    def value_matrices(self, value: _ArrayLike) -> None: ...
    @property
    def advantage_matrices(self) -> npt.NDArray[np.float64]:
        """Wa of every system, A(x, u) = z'Wa z: (n_systems, n + m, n + m), on the paper's
        system [[w2, w3/2], [w3/2, w4]]; settable as ``value_matrices``."""
    @advantage_matrices.setter
    def advantage_matrices(self, value: _ArrayLike) -> None: ...
    def __reduce__(self) -> tuple[Any, tuple[Any, ...], tuple[bytes, bytes, bytes, int, str]]:
        """Pickling (every protocol) by the constructor's arguments (keywords, ``system``
        included, for a ``LinearQuadratic`` system) and ``__getstate__``."""
    def __getstate__(self) -> tuple[bytes, bytes, bytes, int, str]:
        """(weights, diverged flags, generator states, steps, layout): the weights as
        little-endian float64 (w1, w2, w3, w4, each for every system; with ``system``, Wa's
        then Wv's upper-triangle weights, system after system); one byte per flag; 32 bytes
        per generator, 5 per system; the layout names the learner, its system's n and m and
        its method, which a restore must match."""
    def __setstate__(self, state: tuple[bytes, bytes, bytes, int, str]) -> None:
        """Restores a pickled state, all or nothing, with the checks the constructor and the
        weight setters make (this learner's layout, finite weights within any divergence
        bound, flags 0 or 1, no all-zero generator state); ValueError naming what is wrong
        otherwise."""

@final
class QLearning:
    """``n_systems`` independent Q-learners (eq. 7) with Q(x, u) = w2 x^2 + w3 x u + w4 u^2,
    of the paper's 1-D system or, with ``system=``, of any ``LinearQuadratic`` one with dt > 0
    (Q(x, u) = z'Wq z, as ``AdvantageUpdating`` describes for A).

    Same protocol, initial weights, random streams and divergence handling as
    ``AdvantageUpdating`` with the same ``seed`` (the paper's fair comparison), with one
    learning update per time step and no normalization. ``dt`` must be > 0: Q-learning has
    no continuous-time form.

    Default rate: alpha = 1.0, chosen by the same rule from the same scan as
    ``AdvantageUpdating``'s: at dt = 0.03 (and 0.1, 0.3), alpha = 1 learned in ~480 steps
    (1.5 in ~370) and alpha = 2 diverged. The paper optimised Q-learning's rate for each
    simulation; pass your own for such comparisons.
    """

    def __new__(
        cls,
        n_systems: int = 100,
        dt: float | None = None,
        gamma: float | None = None,
        alpha: float = 1.0,
        reward_noise_std: float = 0.0,
        explore_prob: float = 0.5,
        seed: int = 0,
        maximizer: _Maximizer | None = None,
        divergence_bound: float | None = None,
        *,
        system: LinearQuadratic | None = None,
        method: _Method = "direct",
        phi: float | Literal["auto"] | None = None,
        mu: float = 0.1,
        trace: float = 0.01,
    ) -> QLearning:
        """Defaults as ``AdvantageUpdating``'s: the paper's dt and gamma, or the system's.

        ``method``, ``phi``, ``mu``, ``trace`` as ``AdvantageUpdating``'s (Baird 1995), on
        eq. 7's residual delta = R + g Q(x', u*(x')) - Q(x, u): the residual gradient is
        wa += alpha delta (phi(x, u) - g phi(x', u*(x'))), the mix
        wa += alpha delta (phi(x, u) - phi g phi(x', u*(x')))."""
    def learn(
        self, max_steps: int, tol: float | None = None, threads: int | None = None
    ) -> LearnResult:
        """Runs up to ``max_steps`` time steps of the protocol (see ``AdvantageUpdating``)."""
    def update(self, x: _ArrayLike, u: _ArrayLike, reward: _ArrayLike, x_next: _ArrayLike) -> None:
        """One Q-learning update (eq. 7) for every system; ``reward`` is R_dt."""
    def act(self, x: _ArrayLike, explore: bool = False) -> _F64Array:
        """Each system's greedy action under ``maximizer``, or with ``explore`` a uniform
        action with probability ``explore_prob``."""
    def q_value(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array:
        """Q(x, u) for every system."""
    def max_q_value(self, x: _ArrayLike) -> _F64Array:
        """Q at the greedy action under ``maximizer`` for every system (the max over u in
        [-1, 1] for ``"box"``): the max of eq. 7."""
    @property
    def policy_gains(self) -> _F64Array: ...
    @property
    def policy_error(self) -> float: ...
    @property
    def steps_taken(self) -> int: ...
    @property
    def diverged(self) -> npt.NDArray[np.bool_]: ...
    @property
    def divergence_bound(self) -> float | None: ...
    @property
    def maximizer(self) -> _Maximizer: ...
    @property
    def k1(self) -> float: ...
    @property
    def system(self) -> LinearQuadratic | None: ...
    @property
    def n_systems(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def reward_noise_std(self) -> float: ...
    @property
    def explore_prob(self) -> float: ...
    @property
    def method(self) -> _Method:
        """The update's form: "direct" (the paper's), "residual" or "residual_gradient"."""
    @property
    def phi(self) -> float | Literal["auto"] | None:
        """The residual mix: the fixed phi or "auto" (``method="residual"``), 1.0
        (``"residual_gradient"``), None (``"direct"``)."""
    @property
    def mu(self) -> float | None:
        """The margin added to phi0 with ``phi="auto"``, else None."""
    @property
    def trace(self) -> float | None:
        """The traces' rate with ``phi="auto"``, else None."""
    @property
    def phi_auto(self) -> _F64Array | None:
        """With ``phi="auto"``: each system's phi of its last step (0.0 before the
        first), (n_systems,); else None. The traces are part of the pickled state."""
    @property
    def seed(self) -> int: ...
    @property
    def w2(self) -> _F64Array: ...
    @w2.setter
    def w2(self, value: _ArrayLike) -> None: ...
    @property
    def w3(self) -> _F64Array: ...
    @w3.setter
    def w3(self, value: _ArrayLike) -> None: ...
    @property
    def w4(self) -> _F64Array: ...
    @w4.setter
    def w4(self, value: _ArrayLike) -> None: ...
    @property
    def q_matrices(self) -> npt.NDArray[np.float64]:
        """Wq of every system, Q(x, u) = z'Wq z: (n_systems, n + m, n + m), on the paper's
        system [[w2, w3/2], [w3/2, w4]]; settable as ``AdvantageUpdating.value_matrices``."""
    @q_matrices.setter
    def q_matrices(self, value: _ArrayLike) -> None: ...
    def __reduce__(self) -> tuple[Any, tuple[Any, ...], tuple[bytes, bytes, bytes, int, str]]: ...
    def __getstate__(self) -> tuple[bytes, bytes, bytes, int, str]: ...
    def __setstate__(self, state: tuple[bytes, bytes, bytes, int, str]) -> None: ...

@final
class AdvantageLearning:
    """``n_systems`` independent advantage learners (Baird 1995, section 6; Harmon and
    Baird 1996) of a ``LinearQuadratic`` system with dt > 0: one function
    A(x, u) = z'Wa z (z = (x, u)), no V and no normalization, updated toward

        A_max(x) + [R + g A_max(x') - A_max(x)] / (k dt),   A_max(x) = A(x, u*(x)),

    i.e. Baird's A(x, u) <- (1/(k dt)) <R + g A(x', u*)> + (1 - 1/(k dt)) A(x, u*), with
    g = gamma^dt. k > 0 (units 1/time) keeps the action-dependent part of A O(1) as dt
    shrinks (A = V + (Q - V)/(k dt)); k dt = 1 is Q-learning (eq. 7). dt = 0 is refused: the
    update divides by k dt (continuous time is ``AdvantageUpdating``'s).

    Q-learning's protocol, criterion (||K_hat - K||_F, K_hat = Wa_uu^-1 Wa_ux), greedy
    reading, divergence rule and random streams: with the same ``seed`` it starts from the
    same weights and sees the same states, coins, actions and noise as ``QLearning``.

    ``method``, ``phi``, ``mu``, ``trace`` as ``AdvantageUpdating``'s (Baird 1995), with
    delta = target - A(x, u): the residual gradient is wa += alpha delta (phi(x, u) -
    (1 - 1/(k dt)) phi(x, u*(x)) - (g/(k dt)) phi(x', u*(x'))), the mix scales the
    target's gradient by phi (unbiased from one sample for the reasons given there).

    Default rate: alpha = 1.0, ``QLearning``'s default (not tuned for advantage learning;
    with k dt = 1 the two are the same algorithm). ``maximizer=None`` is ``"linear"``.
    """

    def __new__(
        cls,
        n_systems: int = 100,
        *,
        system: LinearQuadratic,
        k: float = 1.0,
        alpha: float = 1.0,
        explore_prob: float = 0.5,
        reward_noise_std: float = 0.0,
        seed: int = 0,
        maximizer: _Maximizer | None = "linear",
        method: _Method = "direct",
        phi: float | Literal["auto"] | None = None,
        mu: float = 0.1,
        trace: float = 0.01,
    ) -> AdvantageLearning: ...
    def learn(
        self, max_steps: int, tol: float | None = None, threads: int | None = None
    ) -> LearnResult:
        """Runs up to ``max_steps`` time steps of the protocol (see ``AdvantageUpdating``)."""
    def update(self, x: _ArrayLike, u: _ArrayLike, reward: _ArrayLike, x_next: _ArrayLike) -> None:
        """One advantage-learning update for every system; ``reward`` is R_dt."""
    def act(self, x: _ArrayLike, explore: bool = False) -> _F64Array:
        """Each system's greedy action under ``maximizer``, or with ``explore`` a uniform
        action with probability ``explore_prob``."""
    def advantage(self, x: _ArrayLike, u: _ArrayLike) -> _F64Array:
        """A(x, u) for every system."""
    def value(self, x: _ArrayLike) -> _F64Array:
        """V(x) = A_max(x), A at the greedy action under ``maximizer``, for every system."""
    @property
    def advantage_matrices(self) -> npt.NDArray[np.float64]:
        """Wa of every system, (n_systems, n + m, n + m); settable as
        ``AdvantageUpdating.advantage_matrices``."""
    @advantage_matrices.setter
    def advantage_matrices(self, value: _ArrayLike) -> None: ...
    @property
    def policy_gains(self) -> _F64Array: ...
    @property
    def policy_error(self) -> float: ...
    @property
    def steps_taken(self) -> int: ...
    @property
    def diverged(self) -> npt.NDArray[np.bool_]: ...
    @property
    def maximizer(self) -> _Maximizer: ...
    @property
    def system(self) -> LinearQuadratic: ...
    @property
    def n_systems(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def gamma(self) -> float: ...
    @property
    def k(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def reward_noise_std(self) -> float: ...
    @property
    def explore_prob(self) -> float: ...
    @property
    def seed(self) -> int: ...
    @property
    def method(self) -> _Method:
        """The update's form: "direct" (the paper's), "residual" or "residual_gradient"."""
    @property
    def phi(self) -> float | Literal["auto"] | None:
        """The residual mix: the fixed phi or "auto" (``method="residual"``), 1.0
        (``"residual_gradient"``), None (``"direct"``)."""
    @property
    def mu(self) -> float | None:
        """The margin added to phi0 with ``phi="auto"``, else None."""
    @property
    def trace(self) -> float | None:
        """The traces' rate with ``phi="auto"``, else None."""
    @property
    def phi_auto(self) -> _F64Array | None:
        """With ``phi="auto"``: each system's phi of its last step (0.0 before the
        first), (n_systems,); else None. The traces are part of the pickled state."""
    def __reduce__(self) -> tuple[Any, tuple[Any, ...], tuple[bytes, bytes, bytes, int, str]]: ...
    def __getstate__(self) -> tuple[bytes, bytes, bytes, int, str]: ...
    def __setstate__(self, state: tuple[bytes, bytes, bytes, int, str]) -> None: ...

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
    ) -> LQRVectorEnvCore: ...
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
        _BoolArray,
        _F32Array | None,
        _F64Array | None,
    ]: ...
    def __getnewargs__(
        self,
    ) -> tuple[
        int, float, float, float, float, float, float | None, float, int | None, str, int
    ]: ...
    def __getstate__(self) -> tuple[bytes, bytes, bytes, bytes, int]: ...
    def __setstate__(self, state: tuple[bytes, bytes, bytes, bytes, int]) -> None: ...
    @property
    def num_threads(self) -> int: ...
    @num_threads.setter
    def num_threads(self, num_threads: int) -> None: ...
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

@final
class LinearQuadraticEnvCore:
    """The state machine of one n-dimensional environment (used by ``LinearQuadraticEnv``)."""

    def __new__(
        cls,
        system: LinearQuadratic,
        reward_noise_std: float,
        init_low: float,
        init_high: float,
        episode_time: float | None,
        x_bound: float | None,
        seed: int,
    ) -> LinearQuadraticEnvCore: ...
    def seed(self, seed: int) -> None: ...
    def reset(self, x0: list[float] | None = None) -> _F64Array: ...
    def step(self, u: _F64Array) -> tuple[_F64Array, float, bool, bool]: ...
    def __getnewargs__(
        self,
    ) -> tuple[LinearQuadratic, float, float, float, float | None, float, int]: ...
    def __getstate__(self) -> tuple[list[float], int, bytes]: ...
    def __setstate__(self, state: tuple[list[float], int, bytes]) -> None: ...
    @property
    def x(self) -> _F64Array: ...
    @property
    def steps(self) -> int: ...
    @property
    def system(self) -> LinearQuadratic: ...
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

@final
class LinearQuadraticVectorEnvCore:
    """The state machine of ``num_envs`` n-dimensional environments (used by
    ``LinearQuadraticVectorEnv``)."""

    def __new__(
        cls,
        num_envs: int,
        system: LinearQuadratic,
        reward_noise_std: float,
        init_low: float,
        init_high: float,
        episode_time: float | None,
        x_bound: float | None,
        max_episode_steps: int | None,
        autoreset_mode: str,
        seed: int,
    ) -> LinearQuadraticVectorEnvCore: ...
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
    def system(self) -> LinearQuadratic: ...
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
