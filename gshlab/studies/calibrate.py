"""Calibration: one model's parameters fitted jointly to measured tests of any kind, by least squares.

The tests (:class:`~gshlab.studies.measured.MeasuredTest`) come from a campaign file (:mod:`gshlab.studies.campaign`:
the lab's own columns, units and signs, a start state per test) or from gshlab's own CSVs (``--data``, here). Each
is simulated with the lab function of its kind — the same run as the single-run command — at its options: those
given, the rest read off its data (:mod:`gshlab.studies.measured`; a start value neither given nor readable is bad
input, never assumed).

**Residuals.** Along each test the simulation is read at the measured rows by its path coordinate (|ε_a| for
triaxial tests, the accumulated |Δσ_a| for oedometers — σ_a is the control, so the residual is e or ε_a at the
measured σ_a —, the accumulated |Δε_a| or |Δq| for cycles). The residual of column c of test t at a measured row is

    r = sqrt(w_t / (n_tc C_t)) · (simulated − measured) / span_tc

with span_tc the span of the measured column in that test, n_tc its rows, C_t the test's fitted columns and w_t its
weight (default 1): every test weighs w_t whatever its kind, length or units, every column of a test alike.

**Admissibility** (:mod:`gshlab.studies.admissible`). A trial outside the model's admissible combinations (vw:
ed0 < ec0 < ei0, f_b's denominator, e0 inside [e_d, e_i] at every test's start pressure) is not simulated: all its
residuals are PENALTY · (1 + Σ violation) times the point's weight, finite and larger than any admissible trial's,
and growing with the violation, so that the search is pushed back. A test whose simulation cannot run at a trial
(the model refuses it) gets the same at zero violation.

**Search.** ``scipy.optimize.least_squares`` (trust-region reflective) within the parameters' admissible ranges
(:class:`gshlab.models.base.Param`, narrowed by ``bounds``), by finite differences, at most ``max_evals``
evaluations. With ``global_search`` first ``scipy.optimize.differential_evolution`` inside the bounds (seeded, at
most ``global_evals`` evaluations; the start values are one member of its population), then least squares from its
best point. A search that ends on its budget has not converged.

**Uncertainty.** The standard errors from the Jacobian J at the optimum (central differences of the weighted
residuals): cov = A⁻¹ Jᵀ V J A⁻¹ with A = JᵀJ and V diagonal, the scatter of each test and column estimated apart
(the mean square of its residuals, times m/(m − n)) — their units, spans and noise differ, so one pooled variance
would misstate the errors of parameters that some columns determine more than others; with one column this is the
textbook s² (JᵀJ)⁻¹, s² = SS/(m − n). Meaningful when the residuals are scatter about the model, not a systematic
misfit. They are ``null`` with ``identifiable: false`` when the smallest singular value of the Jacobian (columns
scaled by the parameters) does not exceed the Jacobian's own uncertainty (the same differences with twice the step,
Richardson): then the data cannot tell the parameters apart (or the residuals are not smooth there). Runs inside
the optimiser skip the lab's post-run audit of left-out effects; the fitted runs are audited and their warnings
reported.
"""
from __future__ import annotations

import contextlib
import io
import math
import time
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..errors import InputError
from ..inputs import number, text_number
from ..tests_lab.options import Option, spelled
from .measured import MeasuredTest, resolve

#: relative finite-difference step: well above the integration noise at the default tolerance
DIFF_STEP = 1e-3
#: residual level (in spans) of a trial that is not admissible or cannot run, before its growth with the violation
PENALTY = 10.0
#: smallest singular value of the column-scaled Jacobian (relative sensitivities), relative to the largest, for the
#: parameters to count as identifiable: below it a direction in parameter space moves the residuals less than their
#: numerical noise (integration error ~ tol, finite differences)
SINGULAR = 1e-8
#: ... and above the uncertainty of the finite-difference Jacobian itself (Weyl: a singular value of J + E lies
#: within |E|₂ of J's, so one larger than |E|₂ is certainly not zero)
NOISE_FACTOR = 1.0
#: differential evolution: population per fitted parameter, default budget of evaluations per fitted parameter. It
#: has converged when its population's costs agree within their statistical resolution — the relative spread of a χ²
#: sum with dof degrees of freedom, sqrt(2/dof), at least 1 % (scipy's tol): members closer than that the data cannot
#: tell apart — or within the cost of an RMS misfit of DE_RMS spans (its atol: noise-free data have costs near zero)
DE_POPSIZE = 10
DE_EVALS_PER_PARAMETER = 2000
DE_RMS = 1e-3
#: correlations above this are reported as "determined mainly as a combination"
STRONG_CORRELATION = 0.95


# ---------------------------------------------------------------------------------------------- gshlab's own CSVs
def load_curve(data, name: str | None = None, data_model: str | None = None):
    """A gshlab CSV (path, in its own dialect: :func:`gshlab.tests_lab.tables.sniff`) or a DataFrame -> (label,
    DataFrame of one model's rows). Rows empty in every column are dropped and counted in ``attrs`` (with the
    dialect); a cell that is not a number (``nan`` included) is bad input naming its row."""
    import pandas as pd

    from ..tests_lab.tables import blank_rows, numbers, read_csv_text

    if isinstance(data, pd.DataFrame):
        df, label, dialect = data.reset_index(drop=True), name or "curve", None
    else:
        label = name or str(data)
        df = read_csv_text(data, "measured curve")
        dialect = df.attrs["dialect"]
    labels = {"model", "material", "status", "test", "kind", "curve"}
    columns = [c for c in df.columns if c not in labels]
    values = {}
    for c in columns:
        if df[c].dtype.kind in "fiub":
            values[c] = df[c].to_numpy(float)
            continue
        v, bad = numbers(df[c], dialect["decimal"] if dialect else ".")
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(f"{label}: column {c}, row {row + 1}: {df[c].iloc[row]!r} is not a number")
        values[c] = v.to_numpy(float)
    numeric = pd.DataFrame(values, index=df.index)
    empty, blank = blank_rows(numeric)
    df, numeric = df[~empty], numeric[~empty]
    if "model" in df:
        models = list(dict.fromkeys(df["model"].astype(str)))
        if data_model is not None:
            if data_model not in models:
                raise InputError(f"{label}: no rows of model {data_model!r} (it has: {', '.join(models)})")
            numeric = numeric[(df["model"].astype(str) == data_model).to_numpy()]
        elif len(models) > 1:
            raise InputError(f"{label} holds several models ({', '.join(models)}): choose one with --data-model")
    numeric = numeric.reset_index(drop=True)
    if len(numeric) < 2:
        raise InputError(f"{label}: a measured curve needs at least two rows")
    for c in columns:
        x = numeric[c].to_numpy(float)
        if np.isnan(x).any():
            raise InputError(f"{label}: column {c} has no value in data row {int(np.flatnonzero(np.isnan(x))[0]) + 1}")
        if not np.all(np.isfinite(x)):
            raise InputError(f"{label}: column {c} holds an infinite value")
    numeric.attrs.update(dialect=dialect, **blank)
    return label, numeric


#: the search's own settings, declared like every lab option (checked the same way from the CLI, Python, TOML)
SEARCH_OPTIONS = {o.name: o for o in (
    Option("max_evals", "int", None, "limit of residual evaluations of the least-squares search", low=1,
           high=10_000_000),
    Option("global_evals", "int", None, "limit of residual evaluations of the global search", low=1,
           high=100_000_000),
    Option("diff_step", "float", DIFF_STEP, "relative finite-difference step of the Jacobian", low=1e-8, high=0.5),
    Option("seed", "int", 0, "seed of the exploration and of the global search", low=0, high=2**63 - 1),
    Option("starts", "int", 4, "at most this many local fits: from the start values, then from the best points of "
           "an exploration, until two reach the same cost (1: least squares from the start values only)", low=1,
           high=1000),
    Option("global_search", "bool", False, "differential evolution inside the bounds first"),
    Option("progress", "bool", False, "a progress line on a terminal's stderr"),
)}


def infer_test(df) -> str:
    """The test a gshlab curve comes from, where the columns make it unambiguous."""
    cols = set(df.columns)
    if "cycle" in cols:
        return "cyclic"
    if "K0" in cols or ("eps_r" in cols and np.max(np.abs(df["eps_r"].to_numpy(float))) == 0.0
                        and "sig_a" in cols):
        return "oedometer"
    if "eps_a" in cols and ("q" in cols or "sig_a" in cols):
        return "triaxial"
    raise InputError(f"cannot tell the test from the curve's columns ({', '.join(map(str, df.columns))}); name it "
                     "(gshlab calibrate TEST ...), or describe a lab's own columns in a campaign file "
                     "(gshlab calibrate --campaign FILE.toml)")


def curve_tests(data, test: str | None, options: dict, columns, source: str, data_model=None) -> list:
    """gshlab CSVs (paths or DataFrames) -> measured tests with the same options ``options`` each."""
    import pandas as pd

    from ..tests_lab.catalog import CALIBRATABLE, get_test

    items = data if isinstance(data, (list, tuple)) else [data]
    if not items:
        raise InputError(f"{spelled('data', source)}: no measured curve given")
    fit_columns = None
    if columns:
        fit_columns = tuple(c.strip() for c in (columns.split(",") if isinstance(columns, str) else columns)
                            if c.strip())
    out, kinds = [], []
    for k, item in enumerate(items, 1):
        label, df = load_curve(item, f"curve {k}" if isinstance(item, pd.DataFrame) else None, data_model)
        try:
            seen = infer_test(df)
        except InputError:
            if test is None:
                raise
            seen = None
        kinds.append((label, seen))
        kind = get_test(test or seen, CALIBRATABLE)
        out.append(MeasuredTest(label, kind, df, dict(options), source, f"curve {label}", fit_columns))
    _one_kind(kinds, test, source)
    return out


def _one_kind(kinds: list, test: str | None, source: str) -> None:
    """The curves of a fit of gshlab CSVs are of the test named — on the command line always one (``gshlab
    calibrate --data`` takes it from the first curve): a triaxial and an oedometer curve were fitted there as two
    triaxial tests, wrong numbers with exit 0. Tests of several kinds are a campaign. Only Python's
    ``gshlab.calibrate(curves)`` without ``test`` takes each curve's kind from its own columns."""
    if test is None and source != "cli":
        return
    seen = [(label, kind) for label, kind in kinds if kind is not None]
    how = ("gshlab calibrate --campaign FILE.toml" if source == "cli" else "gshlab.calibrate_campaign(...)")
    if len({kind for _, kind in seen}) > 1:
        what = ", ".join(f"{label}: {kind}" for label, kind in seen)
        raise InputError(f"the curves are of different tests ({what}): one fit of gshlab CSVs takes one kind of "
                         f"test; fit them jointly in a campaign ({how}, docs/calibration.md)")
    other = [(label, kind) for label, kind in seen if test is not None and kind != test]
    if other:
        label, kind = other[0]
        raise InputError(f"{label} is the curve of {_a(kind)} test (its columns say so), not of {_a(test)} test; "
                         f"fit it as {_a(kind)} test, or tests of several kinds jointly in a campaign ({how}, "
                         "docs/calibration.md)")


def _a(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


# ---------------------------------------------------------------------------------------------- the outcome
@dataclass
class Calibration:
    """The outcome of a fit: the fitted values, the report (the ``--json``), the tests and their simulations."""

    model: str
    names: list
    values: dict
    initial: dict
    report: dict
    tests: list  # MeasuredTest
    fitted: list  # DataFrames of the fitted simulations, one per test (None where it could not run)
    initial_frames: list

    @property
    def converged(self) -> bool:
        return bool(self.report["optimizer"]["success"])

    @property
    def columns(self) -> list:
        """The fitted columns, over all tests, in order of first appearance."""
        return list(dict.fromkeys(c for t in self.tests for c in t.columns))

    def frame(self):
        """The fitted simulations as one long table: ``test`` (the test's name), ``kind``, then the columns every
        simulation has (a CSV never holds an empty cell: an oedometer's K0 beside triaxial tests is left out)."""
        import pandas as pd

        frames = []
        for t, f in zip(self.tests, self.fitted):
            if f is not None:
                f = f.copy()
                f.insert(0, "kind", t.kind.name)
                f.insert(0, "test", t.name)
                frames.append(f)
        if not frames:
            return pd.DataFrame()
        shared = [c for c in frames[0].columns if all(c in f.columns for f in frames[1:])]
        return pd.concat([f[shared] for f in frames], ignore_index=True)

    def figure(self):
        from .figures import calibration_figure

        panels = [{"name": t.name, "kind": t.kind.name, "columns": t.columns, "e0": float(t.values["e0"]),
                   "measured": t.data, "fitted": f, "initial": i,
                   "strain_measure": t.table.strain_measure if t.table is not None else "logarithmic"}
                  for t, f, i in zip(self.tests, self.fitted, self.initial_frames)]
        vals = ", ".join(f"{k} = {v:.4g}" for k, v in self.values.items())
        return calibration_figure(panels, title=f"{self.model} fitted to "
                                                f"{count_tests(t.kind.name for t in self.tests)}: {vals}")


def count_tests(kinds) -> str:
    """'3 triaxial, 2 oedometer tests' (in order of appearance)."""
    n: dict = {}
    for k in kinds:
        n[k] = n.get(k, 0) + 1
    return ", ".join(f"{c} {k}" for k, c in n.items()) + (" tests" if sum(n.values()) > 1 else " test")


# ---------------------------------------------------------------------------------------------- residuals
def read_at(s_sim, frame, cols: list[str], s) -> np.ndarray:
    """The simulated columns (of a table, or a dict of arrays with ``segment``) at path coordinates ``s``, shape
    (len(s), len(cols)): within each segment (reversals are segment boundaries, so nothing is read across a kink)
    the cubic through the four rows around each point — exact at the rows, an error of order h⁴ between them like a
    spline's, without its linear solve —, linear where a segment has fewer than four rows; beyond the simulated end
    (a run that stopped at a limit) its last value."""
    y = np.column_stack([np.asarray(frame[c], float) for c in cols])
    seg = np.asarray(frame["segment"])
    s = np.clip(np.asarray(s, float), s_sim[0], s_sim[-1])
    out = np.empty((len(s), len(cols)))
    done = np.zeros(len(s), bool)
    # rows of each piece: its own rows and the last row of the piece before (where it starts)
    ends = list(np.flatnonzero(np.diff(seg[1:]) != 0) + 1) + [len(seg) - 1]
    i0 = 0
    for i1 in ends:
        xs, ys = s_sim[i0:i1 + 1], y[i0:i1 + 1]
        sel = ~done & (s <= xs[-1])
        if sel.any():
            if len(xs) >= 4 and np.all(np.diff(xs) > 0.0):
                out[sel] = _cubic(xs, ys, s[sel])
            else:
                out[sel] = np.column_stack([np.interp(s[sel], xs, ys[:, j]) for j in range(len(cols))])
            done |= sel
        i0 = i1
    out[~done] = y[-1]
    return out


def _cubic(xs, ys, q) -> np.ndarray:
    """Lagrange cubic through the four rows (xs increasing) around each point q: rows k−2 … k+1 for q in
    (xs[k−1], xs[k]], shifted inwards at the ends."""
    j = np.clip(np.searchsorted(xs, q) - 2, 0, len(xs) - 4)[:, None] + np.arange(4)
    x = xs[j]
    w = np.ones_like(x)
    for m in range(4):
        for k in range(4):
            if k != m:
                w[:, m] *= (q - x[:, k]) / (x[:, m] - x[:, k])
    return np.einsum("qm,qmc->qc", w, ys[j])


@dataclass
class _Recipe:
    """How to run one test at other parameters without its lab function: what its lab run built at one trial (the
    model's class, effects, label and material; the path and start, which do not depend on the parameters) and the
    run's settings; the lab run is the reference (tests/test_calibrate_search.py compares the two)."""

    cls: type
    effects: list
    label: str
    material: str | None
    params: dict
    path: object
    start: object
    settings: tuple  # integrator, tol, max_steps
    pore_pressure: bool

    @classmethod
    def of(cls, res, values) -> "_Recipe":
        m = res.model
        return cls(type(m), sorted(m.effects_on), m.label, getattr(m, "material", None), dict(m.params), res.path,
                   res.start, (values["integrator"], values["tol"], values["max_steps"]), "u_pore" in res.extra)

    def model(self, params: dict):
        m = self.cls({**self.params, **params}, effects=self.effects)
        m.label, m.material = self.label, self.material
        return m


class _Problem:
    """The residual function over all tests, and its bookkeeping (evaluations, runs, penalties, failures)."""

    def __init__(self, tests, model, names, overrides, all_params, command, progress=None):
        self.tests, self.model, self.names, self.command = tests, model, names, command
        self.overrides, self.all_params = dict(overrides), dict(all_params)
        self.base = model.split("+")[0]
        self.evaluations = self.simulations = self.penalised = self.refused = self.short = 0
        #: runs that failed (kind "failure": the step budget, the step size, a singular control) and the first ones
        self.failed = 0
        self.failures: list[str] = []
        self.failed_fitted: set = set()  # the tests whose audited (fitted) run failed
        self.last_error = ""
        self.warnings: set = set()
        self.dropped: dict = {}  # effect -> (largest estimate, tests) over the audited (fitted) runs that warned
        self.recipes: list = [None] * len(tests)
        self.progress = progress
        self.s_meas = [t.coordinate(t.data, t.origin()) for t in tests]
        self.measured = [{c: t.data[c].to_numpy(float) for c in t.columns} for t in tests]
        self.spans = [{c: float(np.ptp(y)) for c, y in m.items()} for m in self.measured]
        self.weights = [{c: math.sqrt(t.weight / (len(t.data) * len(t.columns))) for c in t.columns}
                        for t in tests]
        self.starts = [(t.name, t.start_p, float(t.values["e0"])) for t in tests]
        #: the residuals of each test and column, in order (where each has its own scatter)
        sizes = [len(t.data) for t in tests for _ in t.columns]
        ends = np.cumsum(sizes)
        self.blocks = [slice(int(e - n), int(e)) for e, n in zip(ends, sizes)]
        self.size = int(sum(sizes))  # residuals per evaluation
        self._last = (None, None)  # (x bytes, residuals) of the last evaluation

    def params(self, x) -> dict:
        """The parameter overrides of a trial (the material gives the rest)."""
        p = dict(self.overrides)
        p.update({n: float(v) for n, v in zip(self.names, x)})
        return p

    def margins(self, x):
        from .admissible import margins

        return margins(self.base, {**self.all_params, **self.params(x)}, self.starts)

    def _penalty(self, k: int, level: float) -> np.ndarray:
        t = self.tests[k]
        return np.concatenate([np.full(len(t.data), level * self.weights[k][c]) for c in t.columns])

    def _lab(self, k: int, x, table: bool, audit: bool):
        """One test's run at trial ``x`` by its lab function (the reference, and the first run of each test, which
        leaves the recipe of the faster runs): (its table where ``table``, else its columns as arrays, or None where
        the model refuses the trial; whether it can be compared: not refused, not failed). The lab's audit only where
        asked."""
        from ..tests_lab.common import audit_disabled

        t = self.tests[k]
        self.simulations += 1
        try:
            with contextlib.redirect_stderr(io.StringIO()), \
                    (contextlib.nullcontext() if audit else audit_disabled()):
                run = t.kind.lab_run(dict(t.args, params=self.params(x)), t.source, self.command)
        except InputError as e:
            self._refuse(k, e)
            return None, False
        res = run.results[0]  # calibrate runs one model
        if self.recipes[k] is None:
            self.recipes[k] = _Recipe.of(res, t.values)
        if audit:
            self._audited(k, res)
        ok = not self._failed(k, res)
        if audit and not ok:
            self.failed_fitted.add(t.name)
        return (run.frame() if table else self._columns(res, self.recipes[k])), ok

    def _audited(self, k: int, res) -> None:
        self.warnings.update(res.warnings)
        for eff, v in res.dropped.items():
            if any(f"'{eff}'" in w for w in res.warnings):
                big, names = self.dropped.get(eff, (0.0, []))
                self.dropped[eff] = (max(big, float(v)), names + [self.tests[k].name])

    def _refuse(self, k: int, e: InputError) -> None:
        self.refused += 1
        self.last_error = f"{self.tests[k].name}: {e}"

    def _failed(self, k: int, res) -> bool:
        if res.stopped is None or res.stopped.kind != "failure":
            return False
        self.failed += 1
        if len(self.failures) < 3:
            self.failures.append(f"{self.tests[k].name}: {res.stopped.reason} ({res.stopped.message})")
        return True

    @staticmethod
    def _columns(res, recipe) -> dict:
        from ..tensor import axisym_columns
        from ..tests_lab.common import pore_pressure

        cols = {**axisym_columns(res.stress, res.strain), "e": res.void_ratio, "segment": res.segment}
        if recipe.pore_pressure:
            cols.update(pore_pressure(res))
        return cols

    def _batch(self, jobs: list) -> list:
        """The runs (test k, trial x) by their recipes, as batches of :func:`gshlab.tests_lab.batch.simulate_many`
        (one per run settings); their columns, or None where the model refuses the trial or the run failed."""
        from ..tests_lab.batch import simulate_many

        out: list = [None] * len(jobs)
        groups: dict = {}
        for j, (k, x) in enumerate(jobs):
            recipe = self.recipes[k]
            try:
                model = recipe.model(self.params(x))
            except InputError as e:
                self._refuse(k, e)
                continue
            groups.setdefault(recipe.settings, []).append((j, (model, recipe.path, recipe.start)))
        for (integrator, tol, max_steps), members in groups.items():
            runs = [r for _, r in members]
            self.simulations += len(runs)
            try:
                results = simulate_many(runs, integrator=integrator, tol=tol, max_steps=max_steps)
            except InputError:  # a start the model refuses at this trial: run them one by one to know which
                results = []
                for run in runs:
                    try:
                        results.append(simulate_many([run], integrator=integrator, tol=tol, max_steps=max_steps)[0])
                    except InputError as e:
                        results.append(e)
            for (j, _), res in zip(members, results):
                k = jobs[j][0]
                if isinstance(res, InputError):
                    self._refuse(k, res)
                elif not self._failed(k, res):
                    out[j] = self._columns(res, self.recipes[k])
        return out

    def residuals(self, x, keep: list | None = None, audit: bool = False) -> np.ndarray:
        """Weighted residuals at trial ``x``; with ``keep`` the simulated tables are appended to it (by the lab
        functions, audited where ``audit``)."""
        x = np.asarray(x, float)
        if keep is None and self._last[0] == x.tobytes():
            return self._last[1]
        r = self.residuals_many([x], keep, audit)[0]
        self._last = (x.tobytes(), r)
        return r

    def residuals_many(self, X, keep: list | None = None, audit: bool = False) -> list:
        """The weighted residuals of several trials, their runs simulated as one batch."""
        from .admissible import violation

        n_tests = len(self.tests)
        out: list = [None] * len(X)
        sims: dict = {}
        jobs = []
        for i, x in enumerate(X):
            self.evaluations += 1
            ok, amount, _ = violation(self.margins(x))
            if not ok:
                self.penalised += 1
                if keep is not None:
                    keep.extend([None] * n_tests)
                out[i] = np.concatenate([self._penalty(k, PENALTY * (1.0 + amount)) for k in range(n_tests)])
                continue
            for k in range(n_tests):
                if keep is not None or self.recipes[k] is None:
                    sim, ok = self._lab(k, x, table=keep is not None, audit=audit)
                    if keep is not None:
                        keep.append(sim)
                    sims[i, k] = sim if ok else None
                else:
                    jobs.append((i, k))
        for (i, k), sim in zip(jobs, self._batch([(k, X[i]) for i, k in jobs])):
            sims[i, k] = sim
        for i in range(len(X)):
            if out[i] is None:
                out[i] = self._compare(i, sims)
            if self.progress is not None:
                self.progress.tick(self.evaluations, 0.5 * float(out[i] @ out[i]))
        return out

    def _compare(self, i: int, sims: dict) -> np.ndarray:
        out = []
        for k, t in enumerate(self.tests):
            sim = sims[i, k]
            if sim is None or len(sim["segment"]) < 2:
                out.append(self._penalty(k, PENALTY))
                continue
            s_sim = t.coordinate(sim)
            if s_sim[-1] < self.s_meas[k][-1] * (1.0 - 1e-9):
                self.short += 1  # ended before the measured curve (a limit): the rest meets its last value
            y_sim = read_at(s_sim, sim, t.columns, self.s_meas[k])
            for j, c in enumerate(t.columns):
                out.append(self.weights[k][c] * (y_sim[:, j] - self.measured[k][c]) / self.spans[k][c])
        r = np.concatenate(out)
        return np.where(np.isfinite(r), r, PENALTY)

    def cost(self, x) -> float:
        r = self.residuals(x)
        return 0.5 * float(r @ r)

    def costs(self, X) -> np.ndarray:
        return np.array([0.5 * float(r @ r) for r in self.residuals_many(X)])

    def jacobian(self, u, coords, diff_step: float) -> np.ndarray:
        """Forward differences of the residuals in the search coordinates at ``u``, the columns as one batch: the
        step diff_step times the coordinate's scale (its magnitude; a fraction's range), away from the bounds."""
        u = np.asarray(u, float)
        r0 = self.residuals(coords.to_x(u))
        h = diff_step * coords.scale(u)
        lo, hi = coords.bounds
        h = np.where(u + h > hi, -h, h)
        X = []
        for j in range(len(u)):
            v = u.copy()
            v[j] += h[j]
            X.append(coords.to_x(v))
        R = self.residuals_many(X)
        return np.column_stack([(R[j] - r0) / h[j] for j in range(len(u))])


# ---------------------------------------------------------------------------------------------- bounds
def parse_bounds(items, source: str = "cli") -> dict:
    """``["hs=1000:20000", "n=:0.5"]`` (command line) or ``{"hs": [1000, 20000]}`` -> {name: (low|None, high|None)}."""
    where = "--bounds" if source == "cli" else "bounds"
    if items is None:
        return {}
    if isinstance(items, dict):
        out = {}
        for k, v in items.items():
            if not (isinstance(v, (list, tuple)) and len(v) == 2):
                raise InputError(f"{where}.{k} must be two numbers [low, high], got {v!r}")
            out[k] = tuple(None if x is None else number(x, f"{where}.{k}") for x in v)
        return out
    out = {}
    for it in items:
        if "=" not in it or ":" not in it.split("=", 1)[1]:
            raise InputError(f"--bounds expects NAME=LOW:HIGH (either side may be empty), got {it!r}")
        k, rng = it.split("=", 1)
        a, b = rng.split(":", 1)
        where = f"--bounds {k.strip()}"
        out[k.strip()] = tuple(number(text_number(x, where), where) if x.strip() else None for x in (a, b))
    return out


def _bounds(model_cls, names, user: dict, source: str) -> tuple[np.ndarray, np.ndarray, list]:
    """Admissible ranges of the Param declarations (open ends nudged inwards), narrowed by the user's bounds; and the
    user's bounds that reached beyond the admissible range (clipped to it)."""
    where = "--bounds" if source == "cli" else "bounds"
    params = {p.name: p for p in model_cls.parameters}
    lo, hi, clipped = [], [], []
    for n in names:
        p = params[n]
        a, b = p.low, p.high
        if math.isfinite(a) and p.low_open:
            a = a + 1e-9 * max(1.0, abs(a))
        if math.isfinite(b) and p.high_open:
            b = b - 1e-9 * max(1.0, abs(b))
        if n in user:
            ua, ub = user[n]
            if (ua is not None and ua < a) or (ub is not None and ub > b):
                unit = f" {p.unit}" if p.unit not in ("", "-") else ""
                given = f"[{'' if ua is None else f'{ua:g}'}, {'' if ub is None else f'{ub:g}'}]"
                clipped.append(f"{n} {given} reach beyond its range {p.range_text()}{unit}")
            a = a if ua is None else max(a, ua)
            b = b if ub is None else min(b, ub)
        if not a < b:
            raise InputError(f"{where} {n}: empty range [{a:g}, {b:g}] within the admissible one")
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi), clipped


def _start(names, given, coords, units) -> tuple[np.ndarray, list[str]]:
    """The search's start: the given start values, each moved into its bounds where it lies outside one, and off a
    bound it lies on (:meth:`Coordinates.interior`); a note for every value moved, saying from where to where."""
    lo, hi = coords.lo, coords.hi
    inside = np.clip(given, lo, hi)
    x = coords.to_x(coords.interior(coords.to_u(inside)))
    notes = []
    for j, n in enumerate(names):
        g, v = float(given[j]), float(x[j])
        if abs(v - g) <= 1e-12 * max(abs(g), 1e-300):
            x[j] = g
            continue
        unit = f" {units[n]}" if units[n] not in ("", "-") else ""
        where = (f"outside its bounds [{lo[j]:g}, {hi[j]:g}]" if not lo[j] <= g <= hi[j] else
                 f"on (or within 0.1 % of) a bound of [{lo[j]:g}, {hi[j]:g}] or of its order with the other "
                 "parameters, where least squares would not move")
        notes.append(f"the start value {n} = {g:g}{unit} lay {where}: the search started at {v:.6g}{unit}")
    return x, notes


# ---------------------------------------------------------------------------------------------- the fit
#: runs that fail (not a physical limit: the step budget, the step size) in more than this share of the search's
#: runs make its picture of the cost unreliable: the fit is not converged (exit 1)
FAILED_SHARE = 0.1


def fit_tests(tests: list[MeasuredTest], model, fit, *, material=None, params=None, bounds=None,
              global_search: bool = False, seed: int = 0, max_evals: int | None = None,
              global_evals: int | None = None, diff_step: float = DIFF_STEP, starts: int | None = None,
              progress: bool = False, command: str = "calibrate", source: str = "api",
              options_from: str | None = None, campaign: str | None = None) -> Calibration:
    """Fit parameters ``fit`` of ``model`` (one spec, e.g. ``vw`` or ``vw+igs``) jointly to ``tests``; ``material``
    and ``params`` give the start values and the parameters not fitted; ``source`` says how the user spelled
    things (``cli``, ``toml``, ``api``), ``options_from`` how the search's options were given (default ``source``;
    a campaign's come from the command line or Python). ``starts``: at most this many local fits (default
    :data:`gshlab.studies.search.STARTS`; 1: least squares from the start values only); ``progress``: a progress
    line on a terminal's stderr."""
    from ..models.registry import model_class
    from ..tests_lab.common import build_models, material_params, model_specs, parse_models, spec_parts
    from .admissible import orders, violation
    from .search import STARTS, Coordinates, Progress

    clock = time.perf_counter()
    options_from = options_from or ("api" if source == "toml" else source)
    settings = {"max_evals": max_evals, "global_evals": global_evals, "diff_step": diff_step, "seed": seed,
                "starts": STARTS if starts is None else starts, "global_search": global_search,
                "progress": progress}
    for name, value in settings.items():
        settings[name] = SEARCH_OPTIONS[name].check(value, options_from)
    max_evals, global_evals, diff_step, seed, starts, global_search, progress = (
        settings[k] for k in ("max_evals", "global_evals", "diff_step", "seed", "starts", "global_search",
                              "progress"))
    specs = parse_models(model)
    if len(specs) != 1:
        raise InputError(f"calibrate fits one model: give exactly one {spelled('model', source)}")
    model = specs[0]
    cls = model_class(spec_parts(model)[0])
    names = [n.strip() for n in (fit.split(",") if isinstance(fit, str) else fit) if n.strip()]
    fit_key = spelled("fit", source)
    if not names:
        raise InputError(f"{fit_key} needs at least one parameter name")
    known = {p.name for p in cls.parameters}
    for n in names:
        if n not in known:
            raise InputError(f"{fit_key} {n}: model {model} has no parameter {n!r} (known: {', '.join(sorted(known))})")
    if len(set(names)) != len(names):
        raise InputError(f"{fit_key} names a parameter twice")
    user_bounds = parse_bounds(bounds, source)
    for n in user_bounds:
        if n not in names:
            raise InputError(f"{'--bounds' if source == 'cli' else 'bounds'} {n}: not a fitted parameter "
                             f"({fit_key} {','.join(names)})")
    if len({t.name for t in tests}) != len(tests):
        raise InputError("two tests have the same name: give each its own")

    model_values = {k: v for k, v in (("model", model), ("material", material), ("params", params)) if v}
    # one integrator for the whole fit unless a test asks for one: auto's switch to radau5 where a trial turns out
    # stiff would make neighbouring trials differ by ~tol, which the finite-difference Jacobian reads
    model_values["integrator"] = "dopri5"
    for t in tests:
        igs = any("igs" in s.extra for s in model_specs(model, t.given.get("igs") is True))
        resolve(t, model_values, igs)

    # the start values: the material's and the overrides', exactly as the runs build them
    models0, material0 = build_models(tests[0].values, None)
    m0 = models0[0]
    overrides = _model_overrides(model, tests[0].values.get("params"))
    all_params = dict(m0.params)
    given = np.array([all_params[n] for n in names], dtype=float)
    lo, hi, clipped = _bounds(cls, names, user_bounds, source)
    base = spec_parts(model)[0]
    coords = Coordinates(names, lo, hi, orders(base), all_params)
    problem = _Problem(tests, model, names, overrides, all_params, command)
    how = "--param" if source == "cli" else "params"
    ok, _, broken = violation(problem.margins(given))
    if not ok:
        raise InputError(f"the start values are not admissible for {model}: {'; '.join(broken)} (set other start "
                         f"values with {how})")
    units = {p.name: p.unit for p in cls.parameters}
    x0, moved = _start(names, given, coords, units)
    ok, _, broken = violation(problem.margins(x0))
    if not ok:
        raise InputError(f"the start values moved into the bounds are not admissible for {model}: "
                         f"{'; '.join(broken)} (set start values inside the bounds with {how})")
    global_budget = _global_budget(names, user_bounds, global_evals, source, options_from) if global_search \
        else None
    budget = max_evals or 100 * len(names)

    bar = Progress(progress)
    problem.progress = bar
    try:
        bar.set_stage("the start values")
        initial_frames: list = []
        r0 = problem.residuals(x0, keep=initial_frames)
        if problem.refused:
            raise InputError(f"the simulation cannot run at the start values: {problem.last_error}")
        verdict = None
        if problem.failed:
            verdict = (f"the simulation failed at the start values in {problem.failed} of {len(tests)} tests "
                       f"({'; '.join(problem.failures)}): nothing was fitted")
            search = {"local": None, "global": None, "starts": None}
            x_fit, search_stats = x0, (0, 0)
        else:
            from .search import SAMPLES_PER_PARAMETER

            search = _search(problem, coords, names, x0, lo, hi, set(user_bounds), all_params, orders(base),
                             global_search, seed, global_budget, budget, diff_step, starts,
                             SAMPLES_PER_PARAMETER * len(names), options_from, bar)
            x_fit = search.pop("x")
            search_stats = (problem.failed, problem.simulations)
        bar.set_stage("the report")
        fitted_frames: list = []
        failed_before = problem.failed
        r = problem.residuals(x_fit, keep=fitted_frames, audit=True)
        failed_fit = problem.failed - failed_before
        if verdict is None and failed_fit:
            verdict = (f"the simulation failed at the fitted values in {failed_fit} of {len(tests)} tests "
                       f"({'; '.join(problem.failures[-failed_fit:])})")
        elif verdict is None and search_stats[0] > FAILED_SHARE * search_stats[1]:
            verdict = (f"{search_stats[0]} of the search's {search_stats[1]} runs failed (more than "
                       f"{FAILED_SHARE:.0%}; first: {problem.failures[0]}): the cost it minimised is unreliable")
        jac, jac_error = (None, None) if verdict and (search["local"] is None or failed_fit) else \
            _jacobian(problem, x_fit, r, lo, hi, diff_step)
    finally:
        bar.close()
    head = {"gshlab_version": __version__, "command": command, "campaign": campaign, "model": model,
            "material": material_params(spec_parts(model)[0], material0)[1]}
    report = _report(head, x_fit, jac, jac_error, r, r0, problem, names, x0, given, lo, hi, cls, fitted_frames,
                     search, verdict)
    report["notes"][:0] = moved
    if clipped:
        report["notes"].append(f"the bounds of {'; '.join(clipped)} (docs/parameters.md): the search stayed inside "
                               "the range")
    report["seconds"] = time.perf_counter() - clock
    values = {n: float(v) for n, v in zip(names, x_fit)}
    return Calibration(model, names, values, {n: float(v) for n, v in zip(names, x0)}, report, tests,
                       fitted_frames, initial_frames)


def _model_overrides(model: str, params) -> dict:
    """The parameter overrides that reach ``model`` (flat names, ``vw.hs`` or ``{vw = {...}}``), as the run splits
    them."""
    from ..tests_lab.common import split_overrides

    return split_overrides([model], params)[model]


def _global_budget(names, user_bounds, global_evals, source, options_from) -> int:
    """The global search's budget of evaluations, checked before any work (bounds given, two generations)."""
    open_ = [n for n in names if n not in user_bounds or None in user_bounds[n]]
    if open_:
        how = "--bounds NAME=LOW:HIGH" if source == "cli" else "[bounds] NAME = [LOW, HIGH]"
        raise InputError(f"a global search needs finite bounds for every fitted parameter; give them for "
                         f"{', '.join(open_)} ({how})")
    budget = global_evals or DE_EVALS_PER_PARAMETER * len(names)
    members = DE_POPSIZE * len(names)
    if budget < 2 * members:
        raise InputError(f"the global search needs at least {2 * members} evaluations (two generations of "
                         f"{members}); got a budget of {budget}")
    return budget


def _search(problem, coords, names, x0, lo, hi, bounded, all_params, chains, global_search, seed, global_budget,
            budget, diff_step, starts, samples, options_from, bar) -> dict:
    """The search: differential evolution then least squares from its best point (``global_search``), or least
    squares from the start values and from the best points of an exploration until two fits agree or ``starts``
    have run. Returns the best point ``x`` and the stages' reports (``local``, ``global``, ``starts``)."""
    from .search import AGREE, AGREEING, Coordinates, exploration_box, local_fit, sample

    W = sum(t.weight for t in problem.tests)
    floor = 0.5 * DE_RMS ** 2 * W  # costs below this are noise-free fits: they agree whatever their ratio

    def fit(x, origin):
        bar.set_stage(f"least squares from {origin}")
        before = problem.evaluations
        out = local_fit(problem.residuals, lambda u, c: problem.jacobian(u, c, diff_step), coords, x, budget)
        out.update(origin=origin, start={n: float(v) for n, v in zip(names, x)},
                   evaluations=problem.evaluations - before)
        return out

    glob, explore = None, None
    if global_search:
        bar.set_stage("the global search")
        glob, x_de = _global(problem, coords, names, x0, seed, global_budget)
        fits = [fit(x_de, "the global search's best point")]
    else:
        candidates = []
        if starts > 1:
            box_lo, box_hi = exploration_box(names, x0, lo, hi, bounded)
            source = {n: "bounds" if n in bounded and math.isfinite(a) and math.isfinite(b) else
                      "start value ÷× 2 within the bounds" for n, a, b in zip(names, lo, hi)}
            try:
                box = Coordinates(names, box_lo, box_hi, chains, all_params)
            except InputError:  # the neighbourhood misses the order (a start near its edge): the bounds' box
                box_lo, box_hi = lo, hi
                box = Coordinates(names, lo, hi, chains, all_params)
                source = dict.fromkeys(names, "bounds (the start values' neighbourhood misses the order)")
            X = sample(box, samples, seed)
            bar.set_stage(f"exploring {len(X)} points")
            before = problem.evaluations
            costs = problem.costs(X) if len(X) else np.zeros(0)
            penalty = 0.5 * PENALTY ** 2 * W
            usable = [int(i) for i in np.argsort(costs, kind="stable") if costs[i] < penalty]
            candidates = [X[i] for i in usable]
            explore = {"method": "scrambled Sobol sample of the exploration box (log-uniform where it spans more "
                                 "than a factor 10), evaluated as one batch",
                       "box": {n: [float(a), float(b)] for n, a, b in zip(names, box_lo, box_hi)},
                       "box_source": source,
                       "points": len(X), "admissible": len(usable), "evaluations": problem.evaluations - before,
                       "seed": seed, "best_cost": float(costs[usable[0]]) if usable else None}
        fits = [fit(x0, "the start values")]
        for k, x in enumerate(candidates):
            best = min(f["cost"] for f in fits)
            agree = sum(f["cost"] <= best * (1.0 + AGREE) + floor for f in fits)
            if len(fits) >= starts or agree >= AGREEING:
                break
            fits.append(fit(x, f"sampled point {k + 1} of {len(candidates)}"))
    best_i = min(range(len(fits)), key=lambda i: fits[i]["cost"])
    best = fits[best_i]
    reached = sum(f["cost"] <= best["cost"] * (1.0 + AGREE) + floor for f in fits)
    local = {"method": "scipy.optimize.least_squares (trf) in the search coordinates (gshlab.studies.search), "
                       "Jacobian by forward differences as one batch",
             "success": best["success"], "status": best["status"], "message": best["message"],
             "evaluations": sum(f["evaluations"] for f in fits), "max_evals": budget,
             "jacobian_evaluations": sum(f["jacobians"] for f in fits), "fits": len(fits)}
    report = {"x": best["x"], "local": local, "global": glob}
    report["starts"] = {
        "max_fits": 1 if global_search else starts, "agree": AGREE, "reached_best": reached, "best": best_i,
        "exploration": explore,
        "fits": [{"origin": f["origin"], "start": f["start"], "cost": f["cost"],
                  "values": {n: float(v) for n, v in zip(names, f["x"])}, "success": f["success"],
                  "message": f["message"], "evaluations": f["evaluations"]} for f in fits],
        "wider": _wider(starts, global_search, options_from)}
    return report


def _wider(starts: int, global_search: bool, options_from: str) -> str:
    """How to search wider than this search did, spelled for where its options came from."""
    more = max(2 * starts, 8)
    if options_from == "cli":
        return f"--starts {more}" + ("" if global_search else " or --global (with --bounds for every parameter)")
    return f"starts={more}" + ("" if global_search else " or global_search=True (with bounds for every parameter)")


def _global(problem, coords, names, x0, seed, budget) -> tuple[dict, np.ndarray]:
    """Differential evolution inside the bounds, in the search coordinates; (its report, its best point)."""
    from .search import differential_evolution

    members = DE_POPSIZE * len(names)
    maxiter = budget // members - 1  # the initial population is one generation
    dof = max(problem.size - len(names), 1)
    tol = max(0.01, math.sqrt(2.0 / dof))
    atol = 0.5 * DE_RMS ** 2 * sum(t.weight for t in problem.tests)
    before = problem.evaluations
    x, de = differential_evolution(problem.cost, coords, x0, seed, maxiter, DE_POPSIZE, tol, atol)
    report = {"method": "scipy.optimize.differential_evolution (best1bin, Latin hypercube start, x0 a member) in "
                        "the search coordinates",
              "success": bool(de.success), "message": str(de.message), "evaluations": problem.evaluations - before,
              "max_evals": budget, "generations": int(de.nit), "population": members, "seed": seed,
              "tol": tol, "best_cost": float(de.fun), "best": {k: float(v) for k, v in zip(names, x)}}
    return report, np.asarray(x, float)


def _jacobian(problem, x, r, lo, hi, diff_step) -> tuple[np.ndarray, np.ndarray]:
    """The Jacobian at the optimum by second-order differences with the step h = x·diff_step, and how well it is
    known, per entry: its distance to the same difference with step 2h, over 3 (Richardson: the truncation error of
    a second-order difference grows as h², so this estimates the error at h; integration noise enters it alike).
    Central differences, or one-sided three-point ones taken away from a bound where a central one does not fit."""

    def column(j, h):
        if lo[j] <= x[j] - h and x[j] + h <= hi[j]:
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            return (problem.residuals(xp) - problem.residuals(xm)) / (2.0 * h)
        s = h if x[j] + 2.0 * h <= hi[j] else -h
        x1, x2 = x.copy(), x.copy()
        x1[j] += s
        x2[j] += 2.0 * s
        return (4.0 * problem.residuals(x1) - problem.residuals(x2) - 3.0 * r) / (2.0 * s)

    J = np.zeros((len(r), len(x)))
    err = np.zeros_like(J)
    for j in range(len(x)):
        h = diff_step * (abs(x[j]) if x[j] != 0.0 else 1.0)
        J[:, j] = column(j, h)
        err[:, j] = np.abs(J[:, j] - column(j, 2.0 * h)) / 3.0
    return J, err


# ---------------------------------------------------------------------------------------------- the report
def _report(head, x, jac, jac_error, r, r0, problem, names, x0, given, lo, hi, cls, fitted_frames, search,
            verdict) -> dict:
    m, n = len(r), len(names)
    dof = m - n
    s2 = float(r @ r) / dof if dof > 0 else math.nan
    std = [None] * n
    corr, cond, sv, resolution, identifiable = None, math.inf, np.zeros(0), 0.0, False
    # judged on relative sensitivities (columns times the parameters' scale of the fit), so units do not matter
    scale = np.where(x0 != 0.0, np.abs(x0), 1.0)
    if jac is not None:
        Js = jac * scale
        sv = np.linalg.svd(Js, compute_uv=False) if Js.size else np.zeros(0)
        cond = float(sv[0] / sv[-1]) if len(sv) and sv[-1] > 0 else math.inf
        # a singular value is resolved only above the Jacobian's own uncertainty (spectral norm of its error bound)
        resolution = float(np.linalg.norm(jac_error * scale, 2)) if jac_error.size else 0.0
        identifiable = bool(len(sv) == n and sv[-1] > max(NOISE_FACTOR * resolution, SINGULAR * sv[0]))
    if identifiable and dof > 0:
        # the scatter of each test and column apart (their units, spans and noise differ): per block of residuals
        # its mean square (times m/(m − n) for the fitted parameters), in the sandwich A⁻¹ Jᵀ V J A⁻¹, A = JᵀJ
        v = np.empty(m)
        for b in problem.blocks:
            v[b] = float(r[b] @ r[b]) / (b.stop - b.start) * m / dof
        A_inv = np.linalg.inv(Js.T @ Js)
        cov = A_inv @ (Js.T @ (v[:, None] * Js)) @ A_inv * np.outer(scale, scale)
        d = np.sqrt(np.maximum(np.diag(cov), 0.0))
        std = [float(v) for v in d]
        with np.errstate(invalid="ignore", divide="ignore"):
            c = cov / np.outer(d, d)
        corr = [[float(v) if math.isfinite(v) else None for v in row] for row in c]
    units = {p.name: p.unit for p in cls.parameters}
    fitted = {}
    for i, nme in enumerate(names):
        v = float(x[i])
        fitted[nme] = {"value": v, "initial": float(x0[i]), "given": float(given[i]), "unit": units[nme],
                       "std_error": std[i],
                       "rel_std_error": (std[i] / abs(v)) if std[i] is not None and v != 0 else None,
                       "bounds": [_finite_or_none(lo[i]), _finite_or_none(hi[i])],
                       "at_bound": _on_bound(v, lo[i], hi[i], given[i]) is not None,
                       "bound": _on_bound(v, lo[i], hi[i], given[i])}
    edges = _edges(problem, x)
    tests, per_column = _quality(problem, r)
    rms_scaled = _rms_scaled(problem, r)
    notes = _notes(problem, names, jac is not None, identifiable, sv, resolution, corr, rms_scaled, fitted,
                   fitted_frames, edges, search)
    local, glob = search["local"], search["global"]
    success = verdict is None and bool(local["success"]) and (glob is None or glob["success"])
    return {
        **head,
        "values": {k: f["value"] for k, f in fitted.items()},
        "fitted": fitted,
        "fixed": {k: v for k, v in problem.all_params.items() if k not in names},
        "edges": edges,
        "tests": tests,
        "quality": {"per_column": per_column, "rms_scaled": rms_scaled,
                    "rms_scaled_initial": _rms_scaled(problem, r0), "cost": 0.5 * float(r @ r),
                    "residuals": int(m), "dof": int(dof)},
        "uncertainty": {"identifiable": identifiable, "condition_number": cond if math.isfinite(cond) else None,
                        "smallest_singular_value": float(sv[-1]) if len(sv) else None,
                        "jacobian_resolution": resolution if jac is not None else None,
                        "residual_variance_scaled": s2 if math.isfinite(s2) else None, "correlation": corr,
                        "method": "cov = A⁻¹ JᵀVJ A⁻¹, A = JᵀJ, at the optimum, J by central differences of "
                                  "the weighted residuals, V the mean square residual of each test and column "
                                  "(times m/(m − n)); condition number of J with columns scaled by |parameter|"
                                  if jac is not None else "not computed: the simulations failed"},
        "optimizer": {"success": success, "failed": verdict is not None,
                      "message": verdict or _outcome(local, glob), **search,
                      "evaluations": problem.evaluations, "model_runs": problem.simulations,
                      "penalised_evaluations": problem.penalised, "failed_runs": problem.failed,
                      "failures": list(problem.failures), "refused_runs": problem.refused,
                      "limited_runs": problem.short,
                      "penalty": f"{PENALTY:g} · (1 + violation) per weighted residual"},
        "notes": notes,
        "warnings": sorted(problem.warnings),
    }


def _outcome(local: dict | None, glob: dict | None) -> str:
    if glob is not None and not glob["success"]:
        return f"the global search stopped at its budget of {glob['max_evals']} evaluations ({glob['message']})"
    return local["message"] if local is not None else "nothing was fitted"


def _edges(problem, x) -> list[dict]:
    """The admissibility conditions the fitted values meet within EDGE (e_i0 ≈ e_c0, a test's e0 ≈ e_i(p0)): there
    the data may want a value beyond the admissible set, and the standard errors do not describe it."""
    from .search import EDGE

    return [{"condition": m.text, "margin": float(m.g), "text": _approx(m.text)}
            for m in problem.margins(x) if math.isfinite(m.g) and 0.0 <= m.g < EDGE]


def _approx(condition: str) -> str:
    """'ec0 < ei0' -> 'ec0 ≈ ei0'; 'TX1: e0 <= e_i(p0)' -> 'TX1: e0 ≈ e_i(p0)'."""
    for op in (" <= ", " >= ", " < ", " > "):
        if op in condition:
            return condition.replace(op, " ≈ ", 1)
    return condition


def _on_bound(v: float, lo: float, hi: float, start: float = 0.0) -> str | None:
    """'lower' or 'upper' where ``v`` lies within EDGE of a bound, measured on the parameter's scale: its range's
    width, or where that is wider, the size of the bound, the value or the start (a bound of 0 has no size of its
    own: GSH's lam1 fitted from 329.6 to 4.5e-16 is on its bound 0)."""
    from .search import EDGE

    for bound, side in ((lo, "lower"), (hi, "upper")):
        if math.isfinite(bound):
            scale = max(abs(bound), abs(v), abs(start))
            size = min(hi - lo, scale) if math.isfinite(hi - lo) else scale
            if abs(v - bound) <= EDGE * (size or 1.0):
                return side
    return None


def _quality(problem, r) -> tuple[list, dict]:
    """Per test and column: RMS in gshlab's unit and in the data's, largest miss, R²; and per column over all tests."""
    from ..tests_lab.tables import GSHLAB_UNIT, kind

    tests, pooled = [], {}
    offset = 0
    for k, t in enumerate(problem.tests):
        cols = {}
        for c in t.columns:
            y = t.data[c].to_numpy(float)
            e = r[offset:offset + len(y)] * problem.spans[k][c] / problem.weights[k][c]
            offset += len(y)
            ss_tot = float(np.sum((y - y.mean()) ** 2))
            rms = float(np.sqrt(np.mean(e ** 2)))
            unit = GSHLAB_UNIT[kind(c)]
            data_unit, factor = (t.table.unit(c), abs(t.table.factor(c))) if t.table is not None else (unit, 1.0)
            cols[c] = {"rms": rms, "unit": unit, "rms_data": rms / factor, "data_unit": data_unit,
                       "max_abs": float(np.max(np.abs(e))), "r2": (1.0 - float(e @ e) / ss_tot) if ss_tot > 0 else None,
                       "span": problem.spans[k][c], "points": int(len(y))}
            pooled.setdefault(c, ([], []))
            pooled[c][0].append(e)
            pooled[c][1].append(y)
        opts = {o: v for o, v in t.values.items() if not o.startswith("_") and o not in ("params", "model")}
        read = {k: t.data.attrs.get(k) for k in ("dialect", "blank_rows_dropped", "blank_rows_at_end")}
        tests.append({"name": t.name, "kind": t.kind.name, "file": t.table.path if t.table is not None else None,
                      "rows": len(t.data), "read": read, "weight": t.weight, "start": t.start, "from_data": t.from_data,
                      "given": sorted(t.given),
                      "options": {o: list(v) if isinstance(v, tuple) else v for o, v in opts.items()},
                      "columns": cols})
    per_column = {}
    for c, (es, ys) in pooled.items():
        e, y = np.concatenate(es), np.concatenate(ys)
        ss_tot = float(np.sum((y - y.mean()) ** 2))
        per_column[c] = {"rms": float(np.sqrt(np.mean(e ** 2))), "max_abs": float(np.max(np.abs(e))),
                         "r2": (1.0 - float(e @ e) / ss_tot) if ss_tot > 0 else None, "points": int(len(y))}
    return tests, per_column


def _rms_scaled(problem, r) -> float:
    """The fit's misfit in one number: the weighted mean over the tests of each test's rms of (simulated −
    measured)/span over its fitted columns and rows, sqrt(Σ r² / Σ w_t) — independent of how many rows a test has."""
    return float(np.sqrt(float(r @ r) / sum(t.weight for t in problem.tests)))


def _notes(problem, names, has_jacobian, identifiable, sv, resolution, corr, rms_scaled, fitted, fitted_frames,
           edges, search) -> list[str]:
    notes = []
    n = len(names)
    if has_jacobian and not identifiable:
        notes.append(f"the Jacobian is not resolved within its own accuracy (smallest relative sensitivity "
                     f"{sv[-1]:.2g} against an uncertainty of {resolution:.2g}): either the data cannot determine "
                     "every fitted parameter independently, or the residuals are not smooth here (a run that stops at "
                     "a limit for nearby values, a trial at the edge of the admissible set); standard errors are "
                     "not given")
    if corr is not None:
        pairs = [f"{names[i]}–{names[j]} ({corr[i][j]:+.3f})" for i in range(n) for j in range(i + 1, n)
                 if corr[i][j] is not None and abs(corr[i][j]) > STRONG_CORRELATION]
        if pairs:
            notes.append(f"strongly correlated (|ρ| > {STRONG_CORRELATION:g}): {', '.join(pairs)}; the data "
                         "determine mainly combinations of these parameters (uncertainty.correlation)")
        if rms_scaled < 1e-6:
            notes.append("the residuals are at the level of the integration error (synthetic data?): the standard "
                         "errors reflect numerical noise, not measurement scatter")
    on = [k for k, f in fitted.items() if f["at_bound"]]
    if on or edges:
        what = ([f"on a bound: {', '.join(on)}"] if on else []) + \
            ([f"at the edge of the admissible set: {'; '.join(e['text'] for e in edges)}"] if edges else [])
        notes.append(f"{'; '.join(what)}: the standard errors do not describe such a value, and the data may want "
                     "one beyond it")
    short = [t.name for t, f in zip(problem.tests, fitted_frames) if f is not None and len(f) and
             t.name not in problem.failed_fitted and
             t.coordinate(f)[-1] < t.coordinate(t.data, t.origin())[-1] * (1.0 - 1e-9)]
    if short:
        notes.append(f"at the fitted values the simulation of {', '.join(short)} stops before the end of the "
                     "measured curve (a limit); the rest is compared with its last value")
    elif problem.short:
        notes.append(f"{problem.short} simulated curve(s) during the search stopped at a physical limit before the "
                     "end of the measured one and were compared with their last value")
    if problem.failed:
        notes.append(f"{problem.failed} of {problem.simulations} runs failed (not a physical limit; first: "
                     f"{problem.failures[0]}) and were penalised")
    if problem.refused:
        notes.append(f"the model refused {problem.refused} run(s) at trial values (last: {problem.last_error}); they "
                     "were penalised")
    if problem.penalised:
        notes.append(f"{problem.penalised} trial(s) outside the admissible parameter combinations were penalised, "
                     "not simulated")
    for t in problem.tests:
        n = t.data.attrs.get("blank_rows_dropped") or 0
        if n:
            where = f"the end of {t.table.path}" if t.table is not None else "its end"
            if not t.data.attrs.get("blank_rows_at_end"):
                where = where.replace("the end of ", "").replace("its end", "the file") + " (empty in every column)"
            notes.append(f"{t.name}: {n} blank row{'s' if n > 1 else ''} dropped from {where}")
    for t in problem.tests:
        if "e" in t.data and t.start.get("e0", {}).get("source") != "data":
            first = float(t.data["e"].iloc[0])
            if abs(first - float(t.values["e0"])) > 1e-3 * max(1.0, abs(first)):
                notes.append(f"{t.name}: the given e0 = {float(t.values['e0']):g} differs from the first row of its "
                             f"e column ({first:g})")
    for eff, (big, tests) in sorted(problem.dropped.items()):
        notes.append(f"the fitted runs leave out '{eff}', which changes the stress path of {', '.join(tests)} by up "
                     f"to {big:.2g} (relative; the audit's estimate); to fit with it: "
                     f"{_with_effect(eff, problem)}")
    other = sorted(w for w in problem.warnings if not any(f"'{eff}'" in w for eff in problem.dropped))
    if other:
        notes.append(f"the fitted simulations warned ({len(other)} distinct, all in warnings): {other[0]}")
    return notes


def _with_effect(effect: str, problem) -> str:
    """How to fit again with a left-out effect, spelled for where the tests came from (a campaign, the command line,
    Python): intergranular strain is the model variant vw+igs (with its start value h0 per test)."""
    source = problem.tests[0].source
    if effect == "igs":
        spec = f"{problem.base}+igs"
        return {"toml": f'model = "{spec}" at the top of the campaign and h0 = 0.0 (or the sample\'s) in each '
                        "[[test]]",
                "cli": f"--model {spec} --h0 0", "api": f'model="{spec}", h0=0.0'}[source]
    effects = f"auto,{effect}"
    return {"toml": f'effects = "{effects}" in each [[test]]', "cli": f"--effects {effects}",
            "api": f'effects="{effects}"'}[source]


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def summary_head(rep: dict) -> str:
    """The first line of the summary: what was fitted to what, the search's stages and cost, whether it converged,
    whether the fit is known to be more than local, and the parameters on a bound or at the edge of the admissible
    set."""
    opt = rep["optimizer"]
    glob, local, starts = opt["global"], opt["local"], opt.get("starts")
    explore = starts.get("exploration") if starts else None
    stages = [f"global search {glob['evaluations']}"] if glob else []
    stages += [f"exploration {explore['evaluations']}"] if explore else []
    if local:
        fits = local.get("fits", 1)
        stages.append(f"least squares {local['evaluations']}" + (f" in {fits} fits" if fits > 1 else ""))
    searched = sum(stage.get("evaluations", 0) for stage in (glob, explore, local) if stage)
    stages.append(f"start and report {opt['evaluations'] - searched}")
    verdict = "FAILED" if opt.get("failed") else ("converged" if opt["success"] else "NOT converged")
    head = (f"{rep['model']} fitted to {count_tests(t['kind'] for t in rep['tests'])}: {opt['evaluations']} "
            f"evaluations ({', '.join(stages)}), {opt['model_runs']} model runs in {rep['seconds']:.1f} s, "
            f"{verdict} ({opt['message']})")
    if starts and local:
        fits, reached = len(starts["fits"]), starts["reached_best"]
        if glob:
            head += "; least squares from the global search's best point"
        elif fits == 1:
            head += f"; a local fit from the start values only: to search wider, {starts['wider']}"
        elif reached == 1:
            head += (f"; only 1 of {fits} local fits reached this cost, so it may be a local minimum: to search "
                     f"wider, {starts['wider']}")
        else:
            head += f"; best of {fits} local fits, {reached} reached it"
    on = [f"{k} ({f['bound']}, {f['value']:.6g})" for k, f in rep["fitted"].items() if f["at_bound"]]
    if on:
        head += f"; on a bound: {', '.join(on)}"
    if rep.get("edges"):
        head += f"; at the edge of the admissible set: {', '.join(e['text'] for e in rep['edges'])}"
    return head


# ---------------------------------------------------------------------------------------------- the Python API
def calibrate(data, model: str, fit, test: str | None = None, columns=None, bounds=None, data_model=None,
              max_evals: int | None = None, diff_step: float = DIFF_STEP, global_search: bool = False,
              seed: int = 0, global_evals: int | None = None, starts: int | None = None, progress: bool = False,
              **options) -> Calibration:
    """Fit parameters ``fit`` of ``model`` to gshlab curves ``data`` (CSV paths or DataFrames with gshlab's columns;
    for a lab's own columns, units and signs use :func:`calibrate_campaign`).

    ``test`` ('triaxial', 'oedometer', 'cyclic') is inferred from each curve's columns when omitted (the curves of
    one call are of one test); ``options`` are the test's options as in ``gshlab.triaxial(...)`` (``material=``,
    ``params={...}`` for the start values and fixed parameters, ``p0=``, ``e0=``, ``drained=``, ``tol=``, ...) —
    options not given are read off each curve where it says them (a start state it does not say is an error).
    ``columns`` (default by test) are the measured columns fitted; ``bounds`` ``{name: (low, high)}`` narrow the
    admissible ranges; ``starts`` (default 4) local fits at most, from the start values and an exploration;
    ``global_search`` runs differential evolution first; ``progress`` draws a progress line on a terminal. Returns a
    :class:`Calibration` (``.values``, ``.report`` — the JSON —, ``.figure()``, ``.frame()``).
    """
    opts = dict(options)
    material, params = opts.pop("material", None), opts.pop("params", None)
    tests = curve_tests(data, test, opts, columns, "api", data_model)
    return fit_tests(tests, model, fit, material=material, params=params, bounds=bounds,
                     global_search=global_search, seed=seed, max_evals=max_evals, global_evals=global_evals,
                     diff_step=diff_step, starts=starts, progress=progress,
                     command=f"gshlab.calibrate(model={model!r})", source="api")


def calibrate_campaign(campaign, global_search: bool = False, seed: int = 0, max_evals: int | None = None,
                       global_evals: int | None = None, diff_step: float = DIFF_STEP, starts: int | None = None,
                       progress: bool = False, base_dir: str | None = None, command: str | None = None,
                       options_from: str = "api") -> Calibration:
    """``gshlab calibrate --campaign``: a campaign file (TOML path, or its parsed dict with files relative to
    ``base_dir``, default the working folder) -> :class:`Calibration`. The format is in docs/calibration.md; the
    search's options as :func:`calibrate`'s (``options_from``: "cli" where they came from the command line)."""
    from .campaign import read_campaign

    c = read_campaign(campaign, base_dir)
    return fit_tests(c.tests, c.model, c.fit, material=c.material, params=c.params, bounds=c.bounds,
                     global_search=global_search, seed=seed, max_evals=max_evals, global_evals=global_evals,
                     diff_step=diff_step, starts=starts, progress=progress,
                     command=command or f"gshlab.calibrate_campaign({c.source!r})", source="toml",
                     options_from=options_from, campaign=c.source)


__all__ = ["Calibration", "calibrate", "calibrate_campaign", "fit_tests", "infer_test", "load_curve", "read_at",
           "PENALTY"]
