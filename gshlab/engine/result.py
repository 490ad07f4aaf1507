"""The result of one run: states at the output points, the cost, and why it stopped (if it did)."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from ..tensor import axisym_columns, tensor_columns

#: the columns of :func:`gshlab.tensor.axisym_columns` and :func:`gshlab.tensor.tensor_columns`, in their order
_AXISYM = tuple(axisym_columns(np.ones((1, 6)), np.zeros((1, 6))))
_TENSOR = tuple(tensor_columns(np.ones((1, 6)), np.zeros((1, 6))))

#: the SPEC columns of triaxial, oedometer and cyclic CSVs, in order (u_pore and cycle are added where they apply)
BASE_COLUMNS = ["model", "step", "eps_a", "eps_r", "eps_v", "eps_q", "sig_a", "sig_r", "p", "q", "eta", "e"]


@dataclass
class RunStats:
    """The cost of a run. ``seconds``: wall time of the integration only; ``compile_seconds``: what the run spent
    before it, compiling or loading its kernels (the compiled ones the first time a process switches to them, or for
    an integrator's first run) and importing its libraries (0 afterwards)."""

    steps: int = 0
    rejected: int = 0
    rhs_evals: int = 0
    seconds: float = 0.0
    compile_seconds: float = 0.0
    audit_seconds: float = 0.0  # the estimate of what the left-out effects would have contributed (after the run)
    #: the right-hand sides the audit evaluated (each a control solve, as the run's; the left-out effects' own
    #: state rates and the rows' stresses it also evaluates are cheaper and not counted)
    audit_rhs_evals: int = 0
    error_estimate: float = 0.0
    control_iterations: int = 0
    control_residual: float = 0.0
    jacobians: int = 0  # implicit integrators: Jacobians evaluated (their rhs evaluations are in rhs_evals)
    #: the kernels the run used, in order: "python" (interpreted), "numba" (compiled) or "python+numba" (switched
    #: during the run; the two give the same numbers bit for bit: gshlab.jit)
    backend: str = ""
    #: interpreted integration of a segment that outgrew its step budget and was redone compiled (not in seconds)
    redone_seconds: float = 0.0
    audit_backend: str = ""  # the kernels the audit ran on ("python" or "numba"; "" without an audit)

    def used(self, backend: str) -> None:
        if backend not in self.backend.split("+"):
            self.backend = f"{self.backend}+{backend}" if self.backend else backend

    def add(self, out) -> None:
        self.steps += out.steps
        self.rejected += out.rejected
        self.rhs_evals += out.rhs_evals
        self.error_estimate += out.error_estimate
        self.control_iterations = max(self.control_iterations, out.control_iterations)
        self.control_residual = max(self.control_residual, out.control_residual)
        self.jacobians += getattr(out, "jacobians", 0)

    def as_dict(self) -> dict:
        return {"steps": self.steps, "rejected_steps": self.rejected, "rhs_evals": self.rhs_evals,
                "seconds": self.seconds, "compile_seconds": self.compile_seconds, "audit_seconds": self.audit_seconds,
                "audit_rhs_evals": self.audit_rhs_evals,
                "error_estimate": self.error_estimate,
                "control_iterations_max": self.control_iterations, "control_residual_max": self.control_residual,
                "jacobians": self.jacobians, "backend": self.backend, "redone_seconds": self.redone_seconds,
                "audit_backend": self.audit_backend}


@dataclass
class Stopped:
    """Why a run ended before its path did. kind: 'limit' (a physical limit, exit 0) or 'failure' (exit 1)."""

    reason: str
    step: int  # index of the last output row
    message: str
    kind: str = "limit"

    def as_dict(self) -> dict:
        return {"reason": self.reason, "step": self.step, "message": self.message, "kind": self.kind}


@dataclass
class Result:
    model: object  # gshlab.models.base.Model
    path: object  # gshlab.engine.path.Path
    start: object  # gshlab.engine.path.Start
    integrator: str
    tol: float
    t: np.ndarray
    y: np.ndarray  # (n, 7 + nq): strain (Mandel), void ratio, model state
    segment: np.ndarray  # segment index per row (-1 for the start row)
    cycle: np.ndarray
    stats: RunStats = field(default_factory=RunStats)
    stopped: Stopped | None = None
    extra: dict = field(default_factory=dict)  # lab-level columns (u_pore, ...) set by the test builders
    dropped: dict = field(default_factory=dict)  # effect -> estimated largest relative contribution (audit)
    #: effect -> the rows its estimate covers, where fewer than the run's (the run with it would have stopped there)
    dropped_rows: dict = field(default_factory=dict)
    #: model variant (``vw+igs``) -> the estimated relative change of the stress path were the variant run instead
    #: (the audit's measure of ``dropped``; a note, not an effect left out: gshlab.scenes.VARIANTS)
    variant_changes: dict = field(default_factory=dict)
    #: variant -> the rows its estimate covers, where fewer than the run's (as ``dropped_rows``)
    variant_rows: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    #: where the void ratio left the range of the run's material (gshlab.tests_lab.common.check_void_ratio), if it did
    void_ratio_range: dict | None = None
    #: the density a parameter set calibrated at one density describes (gshlab.tests_lab.common.
    #: check_calibration_density), where the run's material says so
    calibrated_at: dict | None = None
    #: (S, E, ẋ, spin) of each segment's control as solved (gshlab.engine.driver.stacked_controls)
    controls: tuple | None = None
    #: --integrator auto: {"segment": k, "time": t} where the path turned out stiff and the run went on with the
    #: stiff method (``integrator`` then names both, e.g. dopri5+radau5); None otherwise
    stiff_from: dict | None = None
    #: y(t) between the rows (gshlab.engine.solution.Solution) when the run kept it, else None
    solution: object = None
    #: lab columns of rows of this run (``extra``'s function: u_pore, tau, ...), to evaluate them on the solution
    lab_columns: object = None

    @property
    def strain(self) -> np.ndarray:
        return self.y[:, :6]

    @property
    def void_ratio(self) -> np.ndarray:
        return self.y[:, 6]

    @property
    def state(self) -> np.ndarray:
        return self.y[:, 7:]

    @property
    def stress(self) -> np.ndarray:
        """(n, 6) Mandel stress, compression positive, kPa."""
        if "_stress" not in self.__dict__:
            self.__dict__["_stress"] = stress_of(self.model, self.y)
        return self.__dict__["_stress"]

    def frame(self):
        """pandas DataFrame with the SPEC columns, then cycle/u_pore where they apply, then model-state columns."""
        import pandas as pd

        return pd.DataFrame(self.data())

    def data(self, axisym: dict | None = None) -> dict:
        """The columns of :meth:`frame` as arrays, in its order (``model`` as one label for every row); ``axisym``: its
        axisymmetric columns (:func:`gshlab.tensor.axisym_columns` of its stress and strain) where the caller made
        them (a sweep, for a batch of runs at once)."""
        cols = axisym_columns(self.stress, self.strain) if axisym is None else axisym
        data = {"model": self.model.label, "step": np.arange(len(self.t))}
        data.update(cols)
        data["e"] = self.void_ratio
        for k, v in self.extra.items():
            data[k] = v
        if self.path.has_shear:  # a path with shear keeps the full tensors (the axisymmetric columns do not say it)
            for k, v in tensor_columns(self.stress, self.strain).items():
                data.setdefault(k, v)
        if (np.asarray(self.cycle) > 0).any() and "cycle" not in data:
            data["cycle"] = self.cycle
        data["time"] = self.t
        data["segment"] = self.segment
        for k, v in self.model.extra_columns(self.state, self.void_ratio).items():
            data[k] = v
        return data

    def columns(self) -> dict:
        """The table's numeric columns (every column of :meth:`frame` but ``model``), as arrays."""
        data = self.data()
        del data["model"]
        return data

    def columns_at(self, t) -> "ColumnsAt":
        """The columns of :meth:`columns` at the times ``t`` on the run's continuous solution (``solution`` must be
        kept), the lab's own columns (``lab_columns``) included, as floats; ``step`` is then the fractional row
        position. Each group of columns is made when one of them is first read (a located number reads a few)."""
        return ColumnsAt(self, np.atleast_1d(np.asarray(t, dtype=float)))

    def column_sources(self) -> dict:
        """Column of :meth:`columns` -> the group that makes it (step, axisym, state, lab, tensor, model), in its
        order and as :meth:`data` lets a later group's column replace an earlier one's (made once)."""
        got = self.__dict__.get("_column_sources")
        if got is None or got[1] is not self.t:
            src = {"step": "step", **dict.fromkeys(_AXISYM, "axisym"), "e": "state"}
            src.update(dict.fromkeys(self.extra, "lab"))
            if self.path.has_shear:
                for k in _TENSOR:
                    src.setdefault(k, "tensor")
            if (np.asarray(self.cycle) > 0).any() and "cycle" not in src:
                src["cycle"] = "state"
            src.update(time="state", segment="state")
            src.update(dict.fromkeys(self.model.extra_columns(self.state[:1], self.void_ratio[:1]), "model"))
            got = (src, self.t)
            self.__dict__["_column_sources"] = got
        return got[0]

    def _segments(self) -> tuple[np.ndarray, np.ndarray]:
        """(last time, cycle) of each segment of the rows (made once: the located numbers ask many times)."""
        got = self.__dict__.get("_segment_table")
        if got is None or got[2] is not self.t:
            n = int(self.segment.max()) + 1
            got = (np.array([self.t[self.segment == k].max() for k in range(n)]),
                   np.array([self.cycle[self.segment == k][0] for k in range(n)]), self.t)
            self.__dict__["_segment_table"] = got
        return got[0], got[1]

    def metadata(self) -> dict:
        d = {"model": self.model.label, "name": self.model.name, "integrator": self.integrator, "tol": self.tol}
        d.update(self.model.describe())
        d.update(self.stats.as_dict())
        if self.dropped:
            d["dropped"] = dict(self.dropped)
        if self.dropped_rows:
            d["dropped_rows"] = dict(self.dropped_rows)
        if self.variant_changes:
            d["variant_changes"] = dict(self.variant_changes)
        if self.variant_rows:
            d["variant_rows"] = dict(self.variant_rows)
        if self.stiff_from is not None:
            d["stiff_from"] = dict(self.stiff_from)
        if self.stopped is not None:
            d["stopped"] = self.stopped.as_dict()
        if self.void_ratio_range is not None:
            d["void_ratio_range"] = dict(self.void_ratio_range)
        if self.calibrated_at is not None:
            d["calibrated_at"] = dict(self.calibrated_at)
        return d


def stress_of(model, y: np.ndarray) -> np.ndarray:
    """(n, 6) Mandel stress, compression positive, kPa, of the model's engine states y (n, 7 + nq)."""
    from .rhs import stress_rows

    out = np.zeros((len(y), 6))
    stress_rows(int(model.kernel_id), model.param_array, int(model.flags), np.ascontiguousarray(y, float), out)
    return out


class ColumnsAt(Mapping):
    """:meth:`Result.columns_at`: the columns of a run at times on its solution, made by the same formulas as the
    rows' (:meth:`Result.data` of a result whose rows are the run's start and those times: lab columns are measured
    from the start), each group when first read — the axisymmetric ones, the lab's, the full tensors, the model's
    state columns."""

    def __init__(self, result: Result, t: np.ndarray):
        self._result, self._t, self._made, self._rows = result, t, {}, None
        # the start row first: lab columns are measured from it (u_pore = σ_r0 − σ_r, ...)
        self._y = np.vstack([result.y[:1], result.solution(t)])
        self._sources = result.column_sources()

    @property
    def _like(self) -> Result:
        """The run with the start and these times as its rows (made when a group needs more than the states)."""
        if self._rows is None:
            state = self._group("state")
            self._rows = replace(self._result, t=state["time"], y=self._y, segment=state["segment"],
                                 cycle=state["cycle"], extra={}, solution=None)
        return self._rows

    def __len__(self) -> int:
        return len(self._sources)

    def __iter__(self):
        return iter(self._sources)

    def __getitem__(self, name: str) -> np.ndarray:
        got = self._made.get(name)
        if got is None:
            source = self._sources[name]  # KeyError: not a column
            for k, v in self._group(source).items():
                if self._sources.get(k) == source:
                    self._made[k] = np.asarray(v, dtype=float)[1:]
            got = self._made[name]
        return got

    def _group(self, source: str) -> dict:
        r = self._result
        if source == "axisym":  # the one group most numbers read: nothing else made for it
            return axisym_columns(stress_of(r.model, self._y), self._y[:, :6])
        t = np.concatenate([r.t[:1], self._t])
        if source == "step":
            return {"step": np.interp(t, r.t, np.arange(len(r.t), dtype=float))}
        if source == "state":
            ends, cycles = r._segments()
            seg = np.minimum(np.searchsorted(ends, self._t, side="left"), len(ends) - 1)
            return {"e": self._y[:, 6], "cycle": np.concatenate([r.cycle[:1], cycles[seg]]), "time": t,
                    "segment": np.concatenate([r.segment[:1], seg])}
        like = self._like
        if source == "lab":
            return r.lab_columns(like)
        if source == "tensor":
            return tensor_columns(like.stress, like.strain)
        return r.model.extra_columns(like.state, like.void_ratio)
