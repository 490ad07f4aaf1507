"""Radau IIA of order 5: the three-stage collocation method at the Radau points, L-stable and stiffly accurate, with
RADAU5's simplified Newton iteration and error estimate (Hairer & Wanner, Solving ODEs II, §IV.5 Table 5.6 and
§IV.8; their code RADAU5).

For stiff paths (GSH's dynamic granular temperature, the ``relaxation`` reference model), where explicit methods are
held to steps of the size of the fastest time scale whatever the tolerance. Against the L-stable SDIRK4 it has one
order more per step and its three coupled stages cost two linear systems per Newton iteration (one real, one complex)
instead of five stages in sequence.

The method as data: the Butcher matrix of the three collocation stages, written as a four-stage tableau whose first,
explicit stage is f(y0) (weight 0 in the propagated solution, γ0 in the embedded one: Hairer & Wanner's embedded
order-3 formula ŷ1 = y0 + h(γ0 f(y0) + Σ b̂_i f(Y_i)), γ0 the real eigenvalue of A). Everything the kernels need —
the transformation T that block-diagonalises A⁻¹, its eigenvalues, the estimate's weights, the dense output's
quartic Ω — is derived from that matrix here (gshlab.engine.steppers, CO_*) and checked against RADAU5's published
constants in tests/test_integrators.py.

Per step: Newton's stage evaluations (3 right-hand sides per iteration), a Jacobian of the right-hand side by forward
differences only when Newton contracted slowly in the last step (rate above steppers.THETA_REFRESH) or failed, two
LU factorisations (real and complex, of the state's size) when h changes, and one right-hand side f(y1) after
acceptance (the stages' derivatives carry Newton's residual amplified by the stiffness, so the next step's f(y0) is
evaluated, not reused). The output rows between the steps come from the collocation polynomial with a quartic
correction to the step's starting slope (order 4; steppers._prepare_collocation_dense). Stop conditions, model
limits and isotropic crossings are located as for every other method, by recomputing the step to a fraction of its
length (gshlab.engine.events).

What tol means here. The only estimate the method offers without further evaluations is that of its embedded
order-3 solution; the step size control holds it per step at 0.1·tol^0.8 (:meth:`RadauIIA.estimate_tolerance`,
after RADAU5's 0.1·tol^(2/3)), which puts the true error of the propagated order-5 solution below tol (measured on
the bench scenes, benchmarks/README.md, and held by tests/test_integrators.py, test_stiff.py and test_bench.py).
The reported ``error_estimate`` is the sum of those estimates: an upper bound of the error, loose by the two orders
between the embedded and the propagated solution (10× to 10⁶× above the true error on the bench scenes) — what the
method can say about itself, not an estimate of its own error.
"""
import numpy as np

from .base import RungeKutta

_S6 = np.sqrt(6.0)
#: Radau IIA, s = 3 (Hairer & Wanner II, Table IV.5.6)
_A3 = np.array([
    [(88.0 - 7.0 * _S6) / 360.0, (296.0 - 169.0 * _S6) / 1800.0, (-2.0 + 3.0 * _S6) / 225.0],
    [(296.0 + 169.0 * _S6) / 1800.0, (88.0 + 7.0 * _S6) / 360.0, (-2.0 - 3.0 * _S6) / 225.0],
    [(16.0 - _S6) / 36.0, (16.0 + _S6) / 36.0, 1.0 / 9.0],
])
_C3 = np.array([(4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0])


def collocation_constants(A3: np.ndarray, c3: np.ndarray, b3: np.ndarray) -> dict:
    """What the collocation stepper needs from a three-stage matrix A (nodes c, weights b = A's last row): T with
    T⁻¹A⁻¹T = [[γ, 0, 0], [0, α, −β], [0, β, α]] (T's first column the real eigenvector of unit length, its other two
    the real and imaginary part of the eigenvector of α − iβ scaled to last component 1, as RADAU5's), γ0 = 1/γ, the
    embedded weights b̂ of order 3 with γ0 on f(y0), the estimate's weights dd = (b̂ − b)ᵀA⁻¹/γ0, and the
    coefficients of Ω(θ) = ∫₀^θ (t − c1)(t − c2)(t − c3) dt."""
    Ainv = np.linalg.inv(A3)
    w, V = np.linalg.eig(Ainv)
    ir = int(np.argmin(np.abs(w.imag)))
    ic = int(np.argmin(w.imag))  # the eigenvalue α − iβ
    v1 = V[:, ir].real / np.linalg.norm(V[:, ir].real)
    v1 = v1 * np.sign(v1[2])
    vc = V[:, ic] / V[2, ic]
    T = np.column_stack([v1, vc.real, vc.imag])
    TI = np.linalg.inv(T)
    lam = TI @ Ainv @ T
    gamma, alpha, beta = lam[0, 0], lam[1, 1], lam[2, 1]
    g0 = 1.0 / gamma
    b_hat = np.linalg.solve(np.vstack([np.ones(3), c3, c3 ** 2]), [1.0 - g0, 0.5, 1.0 / 3.0])
    dd = (b_hat - b3) @ Ainv / g0
    # ω(t) = t³ − e1 t² + e2 t − e3 with e the elementary symmetric functions of c
    e1, e2, e3 = c3.sum(), c3[0] * c3[1] + c3[0] * c3[2] + c3[1] * c3[2], c3.prod()
    omega = np.array([-e3, e2 / 2.0, -e1 / 3.0, 0.25])
    return {"T": T, "TI": TI, "Lambda": lam, "gamma": gamma, "alpha": alpha, "beta": beta, "gamma0": g0,
            "b_hat": b_hat, "dd": dd, "omega": omega, "omega0": -e3}


class RadauIIA(RungeKutta):
    """The three-stage Radau IIA collocation method (``c``, ``A``, ``b``, ``b_hat`` as a four-stage tableau with the
    explicit stage f(y0) first; see the module docstring), run by gshlab.engine.steppers.radau_step."""

    implicit = True
    kind = 2  # KIND_RADAU
    stage_order = 3  # the stage values are collocation values: Y_i − y(t0 + c_i h) = O(h⁴)

    def __init__(self, name, order, est_order, adaptive, c, A, b, b_hat, description="", error_per_step=False,
                 dense=None, dense_order=None):
        assert dense is None, "the continuous extension is the collocation polynomial (steppers)"
        super().__init__(name, order, est_order, adaptive, c, A, b, b_hat, description, error_per_step)
        # the stages' derivatives from Newton are not f(y1) to the last digit: the next step evaluates it
        self.fsal = False
        self.dense_order = 4
        self.constants = collocation_constants(self.A[1:, 1:], self.c[1:], self.b[1:])
        assert np.allclose(self.constants["b_hat"], self.b_hat[1:]) and np.isclose(self.constants["gamma0"],
                                                                                    self.b_hat[0])

    #: the estimate's tolerance per step, kappa·tol^power. The estimate belongs to the embedded order-3 solution
    #: (∝ h⁴), the path's error to the order-5 one (∝ h⁵ over the path), so an estimate held at tol^(4/5) keeps the
    #: path's error ∝ tol. RADAU5's 0.1·rtol^(2/3) lets it grow like tol^(5/6): measured over the bench scenes and
    #: the relaxation model from 1e-3 to 1e-10, up to 15 tol at 1e-10 (vw triaxial); 0.1·tol^0.8 keeps every one
    #: below 0.6 tol there, for 1.0–1.7× the evaluations. Per step, not per unit step: the per-unit-step rule cost
    #: 2–5× the evaluations on the stiff scenes for the same error (its start-up transients)
    kappa = 0.1
    tol_power = 0.8

    def estimate_tolerance(self, tol: float) -> float:
        return min(self.kappa * tol ** self.tol_power, 0.1) if self.adaptive else tol

    def kernel_constants(self) -> np.ndarray:
        from ..steppers import (CO_ALPHA, CO_BETA, CO_C, CO_DD, CO_GAMMA, CO_OMEGA, CO_OMEGA0, CO_SIZE, CO_T,
                                CO_TI)

        k = self.constants
        co = np.zeros(CO_SIZE)
        co[CO_T:CO_T + 9] = k["T"].ravel()
        co[CO_TI:CO_TI + 9] = k["TI"].ravel()
        co[CO_GAMMA], co[CO_ALPHA], co[CO_BETA] = k["gamma"], k["alpha"], k["beta"]
        co[CO_DD:CO_DD + 3] = k["dd"]
        co[CO_C:CO_C + 3] = self.c[1:]
        co[CO_OMEGA:CO_OMEGA + 4] = k["omega"]
        co[CO_OMEGA0] = k["omega0"]
        return co

    def dense_nodes(self) -> np.ndarray:
        """(c1, c2, ω1…ω4): the collocation polynomial's first nodes and the quartic correction of its continuous
        extension (gshlab.engine.steppers.dense_at, gshlab.engine.solution.StepPieces)."""
        return np.concatenate([self.c[1:3], self.constants["omega"]])

    def check_tableau(self) -> None:
        s = len(self.c)
        assert s == 4 and self.c[0] == 0.0 and not self.A[0].any() and not self.A[:, 0].any(), \
            "a three-stage collocation method after the explicit stage f(y0)"
        assert self.c[-1] == 1.0 and np.allclose(self.A[-1], self.b) and self.b[0] == 0.0, "stiffly accurate"


def _tableau():
    A = np.zeros((4, 4))
    A[1:, 1:] = _A3
    c = np.concatenate([[0.0], _C3])
    b = A[-1].copy()
    k = collocation_constants(_A3, _C3, _A3[-1])
    b_hat = np.concatenate([[k["gamma0"]], k["b_hat"]])
    return c, A, b, b_hat


_c, _A, _b, _b_hat = _tableau()

INTEGRATORS = [RadauIIA(
    name="radau5", order=5, est_order=3, adaptive=True, c=_c, A=_A, b=_b, b_hat=_b_hat, error_per_step=True,
    description="Radau IIA order 5 (RADAU5's Newton and estimate), L-stable, adaptive, collocation dense output; "
                "stiff paths",
)]
