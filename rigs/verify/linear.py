"""The numerical tools the linear analyses share (rigs.verify.stability,
rigs.verify.target_dynamics, rigs.verify.tracking_stability): central differences, the
modal table of a spectrum, the verdict words, the zero-order hold of a plant over a macro
step and the spectral radius. Analysis code: numpy and python-control allowed
(python-control imported where sampled, so that :data:`H_RANGE` is cheap to import).
"""

from __future__ import annotations

import math

import numpy as np

#: Real parts within this band [1/s] are reported as "marginal" (round-off of the FD).
MARGIN_TOL = 1e-9

#: Range of macro steps [s] searched for the sampled-loop limit (brief: 0.1 ms .. 500 ms).
H_RANGE = (1e-4, 0.5)


def central_jacobian(fun, x, eps) -> np.ndarray:
    """Central-difference Jacobian of ``fun(x) -> array`` at ``x`` with steps ``eps``."""
    x = np.asarray(x, dtype=float)
    eps = np.broadcast_to(np.asarray(eps, dtype=float), x.shape)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps[i]
        cols.append((np.asarray(fun(x + d)) - np.asarray(fun(x - d))) / (2.0 * eps[i]))
    return np.column_stack(cols)


def modal(eigs, h: float | None = None) -> list[dict]:
    """Per pole: natural frequency [rad/s], damping ratio [1], decay rate [1/s].

    Continuous poles ``s`` if ``h`` is None, else discrete poles ``z`` mapped by
    ``s = ln(z)/h`` (principal branch).
    """
    rows = []
    for lam in np.atleast_1d(eigs):
        if h is None:
            s = complex(lam)
        elif abs(lam) == 0.0:  # a pure delay state: infinitely fast decay
            s = complex(-math.inf, 0.0)
        else:
            s = complex(np.log(complex(lam))) / h
        wn = abs(s)
        zeta = (-s.real / wn) if 0 < wn < math.inf else float("nan")
        rows.append({"pole": complex(lam), "s": s, "wn": wn, "rate": s.real,
                     "freq": abs(s.imag), "zeta": zeta,
                     "mag": abs(complex(lam))})
    return rows


def verdict(max_real: float, tol: float = MARGIN_TOL) -> str:
    """Stability words for the largest real part [1/s] of a continuous spectrum."""
    if max_real < -tol:
        return "asymptotically stable"
    if max_real > tol:
        return "unstable"
    return "marginal (linearisation inconclusive)"

def zoh(A, B, h: float):
    """``(Phi, Gamma)`` of the plant held over ``h`` [s] (``control.sample_system``)."""
    import control

    n, m = B.shape
    sysd = control.sample_system(control.ss(A, B, np.eye(n), np.zeros((n, m))), h,
                                 method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def spectral_radius(M) -> float:
    """max |eig(M)| [1]."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def pole_text(z: complex, fmt: str = ".4f") -> str:
    """A pole as text: ``+a`` if real, ``+a±bj`` for a complex pair."""
    z = complex(z)
    if abs(z.imag) < 1e-12:
        return f"{z.real:+{fmt}}"
    return f"{z.real:+{fmt}}±{abs(z.imag):{fmt}}j"

