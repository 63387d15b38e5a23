r"""Floating-point operations of one Cold-Start iteration (the paper's "~850 FLOPs", §3.7).

One iteration of the paper's update on the 5-DOF arm (n = 5 joints, m = 3 task rows):

.. math::

    \Delta q = z + J_\lambda (e - J z), \quad z = k \nabla w(q), \quad
    J_\lambda = J^T (J J^T + \lambda^2 I)^{-1},

counted by *executing* it on scalars that count their operations (:class:`Num`): every
``+ − × ÷`` is one FLOP, ``sqrt`` is one FLOP (also listed on its own), ``sin``/``cos`` are
listed separately (a library call, ~15-20 FLOPs each as a polynomial on an FPU without them).
The result is checked against :func:`qpik.dls.dls_step` and the library's ``∇w``, so the count
is of a correct implementation, not of a sketch. Two variants:

* ``generic`` — a dense 4x4-homogeneous implementation (the DH matrices built in full; every
  multiplication counted, also by 0 or 1);
* ``structured`` — the same code with operations on the exact constants 0 and ±1 of the DH table
  (``α = 0, π/2``) skipped, as a hand-written or code-generated kernel would.

Stages: (1) joint transforms and frames (forward kinematics), (2) Jacobian columns
``z_{i-1} × (p_e − p_{i-1})``, (3) ``A = J Jᵀ`` and ``w = sqrt(det A)``, (4) the kinematic Hessian
``H_{jk} = z_{min} × J_{max}`` and ``∇w_j = w Σ H_j ∘ (A⁻¹ J)`` (A factorised once by LDLᵀ),
(5) the DLS step ``z + Jᵀ (A + λ² I)⁻¹ (e − J z)``, (6) the position error and the update
``q ← q + Δq``.
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from typing import Any

import numpy as np

from qpik.dls import dls_step
from qpik.robots import paper_arm

_COUNT: Counter[str] = Counter()
_STAGE = ["?"]
_SKIP = [False]


def _trivial(x: Any) -> bool:
    return _SKIP[0] and not isinstance(x, Num) and x in (0.0, 1.0, -1.0)


class Num:
    """A float that counts its arithmetic in the current stage (module doc)."""

    __slots__ = ("v",)

    def __init__(self, v: float) -> None:
        self.v = float(v)

    @staticmethod
    def _val(x: Any) -> float:
        return x.v if isinstance(x, Num) else float(x)

    def _op(self, other: Any, f: Any) -> Any:
        _COUNT[_STAGE[0]] += 1
        return Num(f(self.v, self._val(other)))

    def __add__(self, o: Any) -> Any:
        return self if _trivial(o) and o == 0.0 else self._op(o, lambda a, b: a + b)

    __radd__ = __add__

    def __sub__(self, o: Any) -> Any:
        return self if _trivial(o) and o == 0.0 else self._op(o, lambda a, b: a - b)

    def __rsub__(self, o: Any) -> Any:
        if _trivial(o) and o == 0.0:
            return -self
        return self._op(o, lambda a, b: b - a)

    def __mul__(self, o: Any) -> Any:
        if _trivial(o):
            return 0.0 if o == 0.0 else (self if o == 1.0 else -self)
        return self._op(o, lambda a, b: a * b)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> Any:
        return self._op(o, lambda a, b: a / b)

    def __rtruediv__(self, o: Any) -> Any:
        return self._op(o, lambda a, b: b / a)

    def __neg__(self) -> Num:  # a sign flip, not counted
        return Num(-self.v)


def _sqrt(x: Any) -> Num:
    _COUNT[_STAGE[0]] += 1
    _COUNT["sqrt"] += 1
    return Num(math.sqrt(Num._val(x)))


def _trig(x: float) -> tuple[Num, Num]:
    _COUNT["sin/cos"] += 2
    return Num(math.cos(x)), Num(math.sin(x))


def _const(x: float) -> float:
    """A DH constant, with rounding noise of cos(π/2) etc. removed."""
    return 0.0 if abs(x) < 1e-12 else (1.0 if abs(x - 1) < 1e-12 else x)


def _add(a: Any, b: Any) -> Any:
    if _trivial(a) and a == 0.0:
        return b
    if _trivial(b) and b == 0.0:
        return a
    return a + b


def _dot(a: list[Any], b: list[Any]) -> Any:
    """Σ a_i b_i skipping the trivial terms (structured variant)."""
    acc: Any = 0.0
    for x, y in zip(a, b, strict=True):
        acc = _add(acc, x * y)
    return acc


def _dot_dense(a: list[Any], b: list[Any]) -> Any:
    acc = a[0] * b[0]
    for x, y in zip(a[1:], b[1:], strict=True):
        acc = acc + x * y
    return acc


def dot(a: list[Any], b: list[Any]) -> Any:
    """Σ a_i b_i (``n`` multiplications, ``n − 1`` additions when dense)."""
    return _dot(a, b) if _SKIP[0] else _dot_dense(a, b)


def cross(a: list[Any], b: list[Any]) -> list[Any]:
    """a × b (6 multiplications, 3 subtractions)."""
    return [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]


def _ldlt_solve(A: list[list[Any]], rhs: list[list[Any]]) -> list[list[Any]]:
    """Solve ``A X = R`` for a symmetric positive-definite 3x3 ``A`` (LDLᵀ), columns of ``R``."""
    d0 = A[0][0]
    l10 = A[1][0] / d0
    l20 = A[2][0] / d0
    d1 = A[1][1] - l10 * A[1][0]
    l21 = (A[2][1] - l20 * A[1][0]) / d1
    d2 = A[2][2] - l20 * A[2][0] - l21 * l21 * d1
    out = []
    for r in rhs:
        y0 = r[0]
        y1 = r[1] - l10 * y0
        y2 = r[2] - l20 * y0 - l21 * y1
        x2 = y2 / d2
        x1 = y1 / d1 - l21 * x2
        x0 = y0 / d0 - l10 * x1 - l20 * x2
        out.append([x0, x1, x2])
    return out


def iteration(
    q: np.ndarray, x_target: np.ndarray, lam: float, k: float, *, structured: bool
) -> tuple[np.ndarray, dict[str, int]]:
    """One counted iteration on the paper arm; returns ``(Δq, counts by stage)``."""
    _COUNT.clear()
    _SKIP[0] = structured
    robot = paper_arm()
    n = robot.n
    # (1) forward kinematics: T_i = T_{i-1} A_i, 3x4 part (rotation R, position p)
    _STAGE[0] = "1 forward kinematics"
    R: list[list[Any]] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    p: list[Any] = [0.0, 0.0, 0.0]
    axes, points = [], []
    for row, qi in zip(robot.rows, q, strict=True):
        axes.append([R[0][2], R[1][2], R[2][2]])
        points.append(list(p))
        c, s = _trig(float(qi) + row.offset)
        ca, sa = _const(math.cos(row.alpha)), _const(math.sin(row.alpha))
        a, d = _const(row.a), _const(row.d)
        Ai = [[c, -s * ca, s * sa], [s, c * ca, -c * sa], [0.0, sa, ca]]
        ti = [a * c, a * s, d]
        p = [_add(dot(R[r], ti), p[r]) for r in range(3)]
        R = [
            [dot(R[r], [Ai[0][col], Ai[1][col], Ai[2][col]]) for col in range(3)] for r in range(3)
        ]
    pe = p
    # (2) Jacobian columns
    _STAGE[0] = "2 Jacobian"
    J_cols = [cross(axes[i], [pe[r] - points[i][r] for r in range(3)]) for i in range(n)]
    J = [[J_cols[i][r] for i in range(n)] for r in range(3)]
    # (3) A = J Jᵀ (6 distinct entries) and w = sqrt(det A)
    _STAGE[0] = "3 J Jᵀ and w"
    A = [[None] * 3 for _ in range(3)]
    for r in range(3):
        for c2 in range(r + 1):
            A[r][c2] = A[c2][r] = dot(J[r], J[c2])
    det = (
        A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1])
        - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
        + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0])
    )
    w = _sqrt(det)
    # (4) Hessian and ∇w_j = w Σ_ab H_j[a, b] (A⁻¹ J)[a, b]
    _STAGE[0] = "4 Hessian and ∇w"
    H = {}
    for i in range(n):
        for j in range(i, n):
            H[i, j] = cross(axes[i], J_cols[j])  # ∂J_j/∂q_i for i <= j, = ∂J_i/∂q_j
    B_cols = _ldlt_solve(A, J_cols)  # columns of A⁻¹ J
    grad = []
    for jj in range(n):
        flat_h, flat_b = [], []
        for col in range(n):
            h = H[min(jj, col), max(jj, col)]
            flat_h += h
            flat_b += B_cols[col]
        grad.append(w * dot(flat_h, flat_b))
    # (5) DLS step with the damped projector: Δq = z + Jᵀ (A + λ²I)⁻¹ (e − J z)
    _STAGE[0] = "6 error and update"
    e = [x_target[r] - pe[r] for r in range(3)]
    _STAGE[0] = "5 DLS step"
    lam2 = Num(lam) * lam
    Ad = [[A[r][c2] + lam2 if r == c2 else A[r][c2] for c2 in range(3)] for r in range(3)]
    z = [Num(k) * g for g in grad]
    rhs = [e[r] - dot(J[r], z) for r in range(3)]
    y = _ldlt_solve(Ad, [rhs])[0]
    dq = [z[i] + dot(J_cols[i], y) for i in range(n)]
    _STAGE[0] = "6 error and update"
    q_new = [Num(float(qi)) + dqi for qi, dqi in zip(q, dq, strict=True)]
    del q_new
    counts = dict(_COUNT)
    return np.array([Num._val(x) for x in dq]), counts


def run(out_dir: Any = None, quick: bool = False, **_: Any) -> dict[str, Any]:
    """Count both variants at ``q_home`` and check them against the library (module doc)."""
    robot = paper_arm()
    q = np.full(5, 0.5)
    x_t = np.array([0.070, 0.030, 0.060])
    lam, k = 0.01, 0.05
    x, jac, _, grad = robot.kinematics(q)
    ref = dls_step(jac, x_t - x, lam, k * grad)
    out: dict[str, Any] = {"q": q.tolist(), "damping_m": lam, "nullspace_gain": k}
    for variant in ("generic", "structured"):
        dq, counts = iteration(q, x_t, lam, k, structured=variant == "structured")
        stages = {s: c for s, c in sorted(counts.items()) if s[0].isdigit()}
        total = sum(stages.values())
        out[variant] = {
            "stages": stages,
            "total_flops": total,
            "without_nullspace_flops": total - stages.get("4 Hessian and ∇w", 0),
            "sqrt": counts.get("sqrt", 0),
            "sin_cos": counts.get("sin/cos", 0),
            "max_abs_diff_vs_library": float(np.max(np.abs(dq - ref))),
        }
    return out


def main() -> int:
    """Print the counts."""
    res = run()
    for variant in ("generic", "structured"):
        v = res[variant]
        print(f"{variant}: {v['total_flops']} FLOPs ({v['without_nullspace_flops']} without ∇w), ")
        for s, c in v["stages"].items():
            print(f"  {s}: {c}")
        print(f"  + {v['sin_cos']} sin/cos; |Δq − library| = {v['max_abs_diff_vs_library']:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
