"""The force controller of the bench: a PI on the voltage error, written once.

Every consumer takes its equations from here:

* the nonlinear plant integrates the continuous law (:func:`pi_law`, CasADi expressions);
* the linear loops, the tuner and the sensitivities use its transfer function
  ``C(s) = K_p + K_i/s`` (:func:`pi_tf_coefficients`);
* sampled-data loops (the MPC runner's fallback, the PI sampled at the MPC's rate, exported C code)
  use the discrete form (:func:`discrete_pi_function`, a compiled CasADi Function of the same law).

The law, on the error ``e = V_set - V_fb`` [V] with output limit ``+-V_max`` [V]::

    v     = K_p e + q                      (unsaturated output)
    v_sat = min(max(v, -V_max), V_max)     (the D/A limit)
    dq/dt = K_i e + (v_sat - v)/T_aw       (back-calculation, tracking time T_aw)
    dq/dt = K_i e  unless  v != v_sat and e v > 0, then 0   (clamping: conditional integration)

Discrete forms at the sample time ``Ts`` (the error held over each interval):

* ``"zoh"``: ``u_k = K_p e_k + q_k``, ``q_{k+1} = q_k + Ts dq/dt|_k`` -- the exact integral of the held
  error, ``C(z) = K_p + K_i Ts/(z - 1)``; first order in ``Ts`` against the continuous PI.
* ``"tustin"``: ``u_k = (K_p + K_i Ts/2) e_k + q_k``, same update of ``q``; ``C(z) = K_p + K_i (Ts/2)(z+1)/(z-1)``,
  second order in ``Ts``.
"""

from __future__ import annotations

import casadi as ca

from ..errors import InputError
from ..fastcall import FastFunction
from ..threads import built_once

__all__ = ["ANTI_WINDUP", "DISCRETISATIONS", "pi_law", "pi_tf_coefficients", "discrete_pi_function", "DiscretePI",
           "tracking_time"]

ANTI_WINDUP = ("back-calculation", "clamping")
DISCRETISATIONS = ("zoh", "tustin")


def tracking_time(K_p: float, K_i: float) -> float:
    """The default back-calculation tracking time [s]: the integral time ``T_i = K_p/K_i``.

    Astrom and Hagglund (*Advanced PID Control*, ISA 2006, sec. 3.5) advise a tracking time of the order
    of the integral time for a PI (``sqrt(T_i T_d)`` with derivative action): much shorter and the
    integrator is reset by measurement noise, much longer and it winds up (docs/controllers.md K1).
    """
    if not K_i > 0:
        raise InputError(f"K_i = {K_i!r} 1/s: the tracking time T_i = K_p/K_i needs K_i > 0")
    return float(K_p) / float(K_i)


def _check(anti_windup: str) -> None:
    if anti_windup not in ANTI_WINDUP:
        raise InputError(f"anti_windup = {anti_windup!r}: must be one of {', '.join(ANTI_WINDUP)}")


def pi_law(e, q, K_p, K_i, V_max, T_aw, anti_windup: str = "back-calculation", feedforward=0.0, applied=None):
    """``(v, v_sat, dq/dt)`` of the PI for error ``e`` [V] and integrator state ``q`` [V].

    ``feedforward`` [V] is added to the output before the limit (a reference or disturbance
    feedforward; the anti-windup sees the total). ``applied`` [V], when given, is the actuator
    signal actually applied (another controller in charge): back-calculation then tracks it, which
    keeps the PI ready for a bumpless take-over. Works on CasADi symbols and on floats.
    """
    _check(anti_windup)
    v = K_p * e + q + feedforward
    v_sat = ca.fmin(ca.fmax(v, -V_max), V_max)
    u_act = v_sat if applied is None else applied
    if anti_windup == "back-calculation":
        dq = K_i * e + (u_act - v) / T_aw
    else:
        # integrate unless the output is limited and the error drives it further into the limit
        winding = ca.logic_and(ca.fabs(v) > V_max, e * v > 0)
        dq = ca.if_else(winding, 0.0, K_i * e)
    return v, v_sat, dq


def pi_tf_coefficients(K_p, K_i) -> tuple[list, list]:
    """``(num, den)`` of ``C(s) = K_p + K_i/s`` in ascending powers of ``s`` (floats or CasADi symbols)."""
    return [K_i, K_p], [0.0, 1.0]


@built_once(maxsize=8)
def discrete_pi_function(method: str = "zoh", anti_windup: str = "back-calculation") -> ca.Function:
    """``(e, q, ff, applied, track, K_p, K_i, V_max, T_aw, Ts) -> (u, q_next, v)``: one sample of the discrete PI.

    ``u`` is the limited output [V], ``v`` the unlimited one; with ``track = 1`` the integrator
    tracks ``applied`` instead of ``u`` (see :func:`pi_law`). Built from :func:`pi_law`; the module
    docstring gives the two discretisations.
    """
    _check(anti_windup)
    if method not in DISCRETISATIONS:
        raise InputError(f"method = {method!r}: must be one of {', '.join(DISCRETISATIONS)}")
    names = ("e", "q", "ff", "applied", "track", "K_p", "K_i", "V_max", "T_aw", "Ts")
    e, q, ff, applied, track, K_p, K_i, V_max, T_aw, Ts = (ca.SX.sym(k) for k in names)
    # Tustin: the proportional path carries half a sample of integral action on the current error
    kp_eff = K_p + (0.5 * K_i * Ts if method == "tustin" else 0.0)
    v, v_sat, _ = pi_law(e, q, kp_eff, K_i, V_max, T_aw, anti_windup, ff)
    _, _, dq = pi_law(e, q, kp_eff, K_i, V_max, T_aw, anti_windup, ff, applied=track * applied + (1 - track) * v_sat)
    return ca.Function(f"pi_{method}", [e, q, ff, applied, track, K_p, K_i, V_max, T_aw, Ts], [v_sat, q + Ts * dq, v],
                       list(names), ["u", "q_next", "v"])


class DiscretePI:
    """A sampled PI with its state, from the one law (for sampled-data loops in Python).

    Parameters
    ----------
    K_p, K_i, V_max, T_aw : float
        Gains [V/V, 1/s], output limit [V], tracking time [s].
    Ts : float
        Sample time [s].
    method : {"zoh", "tustin"}
    anti_windup : {"back-calculation", "clamping"}

    Examples
    --------
    >>> pi = DiscretePI(K_p=2.0, K_i=10.0, V_max=10.0, T_aw=0.1, Ts=1e-3)
    >>> pi.step(0.5)          # K_p e on the first sample (q = 0)
    1.0
    >>> round(pi.q, 6)        # Ts K_i e
    0.005
    """

    def __init__(self, K_p: float, K_i: float, V_max: float, T_aw: float, Ts: float, *, method: str = "zoh",
                 anti_windup: str = "back-calculation", q0: float = 0.0):
        self.params = (float(K_p), float(K_i), float(V_max), float(T_aw), float(Ts))
        self.method, self.anti_windup = method, anti_windup
        self._f = discrete_pi_function(method, anti_windup)
        # called on numpy buffers: a plain Function call converts its ten arguments through DM, about 0.1 ms a
        # sample against 10 us here (the sampled loops step a PI 15,000 times in the report)
        self._call = FastFunction(self._f)
        self.q = float(q0)

    def __getstate__(self) -> dict:  # the numpy-buffer call is rebuilt where the PI is unpickled or copied
        return {k: v for k, v in self.__dict__.items() if k not in ("_f", "_call")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._f = discrete_pi_function(self.method, self.anti_windup)
        self._call = FastFunction(self._f)

    @classmethod
    def of_bench(cls, bench, Ts: float, *, method: str = "zoh", q0: float = 0.0) -> DiscretePI:
        """The bench's PI (gains, limit, anti-windup) sampled at ``Ts``."""
        return cls(bench.K_p, bench.K_i, bench.V_max, bench.T_aw, Ts, method=method,
                   anti_windup=bench.anti_windup, q0=q0)

    def output(self, e: float, ff: float = 0.0) -> float:
        """The limited output [V] for error ``e`` [V], the state left as it is."""
        return float(self._call(e, self.q, ff, 0.0, 0.0, *self.params)[0][0, 0])

    def step(self, e: float, ff: float = 0.0, applied: float | None = None) -> float:
        """The limited output [V] for error ``e`` [V]; advances the integrator by one sample.

        ``applied`` [V]: the signal actually sent to the valve when another controller is in charge;
        the integrator then tracks it (bumpless take-over).
        """
        track = 0.0 if applied is None else 1.0
        u, q_next, _ = self._call(e, self.q, ff, 0.0 if applied is None else applied, track, *self.params)
        self.q = float(q_next[0, 0])
        return float(u[0, 0])
