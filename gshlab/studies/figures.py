"""Figures of the studies: response envelopes in the Rendulic plane, sweep overviews, calibration fits, and the
figure of a lab run as ``--plot`` draws it (:func:`lab_figure`, its title and legend from :func:`describe`)."""
from __future__ import annotations

import math

import numpy as np

from ..plot import _plt, _style
from ..tensor import SQRT2

LABELS = {
    "eps_a": ("axial strain ε_a", "%", 100.0), "eps_r": ("radial strain ε_r", "%", 100.0),
    "eps_v": ("volumetric strain ε_v (compaction +)", "%", 100.0), "eps_q": ("deviatoric strain ε_q", "%", 100.0),
    "sig_a": ("axial stress σ_a", "kPa", 1.0), "sig_r": ("radial stress σ_r", "kPa", 1.0),
    "p": ("mean effective stress p", "kPa", 1.0), "q": ("deviator stress q", "kPa", 1.0),
    "eta": ("stress ratio η = q/p", "-", 1.0), "e": ("void ratio e", "-", 1.0),
    "u_pore": ("excess pore pressure u", "kPa", 1.0), "K0": ("K0 = σ_r/σ_a", "-", 1.0),
    "gamma": ("shear strain γ = 2ε_12", "%", 100.0), "tau": ("shear stress τ = σ_12", "kPa", 1.0),
    "sig_v": ("vertical stress σ_v", "kPa", 1.0), "sig_h": ("horizontal stress σ_h", "kPa", 1.0),
}


def label(col: str) -> tuple[str, float]:
    """Axis label with unit, and the factor from the column's value to the plotted one."""
    text, unit, f = LABELS.get(col, (col, "", 1.0))
    return (f"{text} [{unit}]" if unit else text), f


def nice_increment(x: float) -> float:
    """The 1-2-5 number at or below x."""
    if not (x > 0 and math.isfinite(x)):
        return 1e-3
    k = math.floor(math.log10(x))
    m = x / 10 ** k
    return (5.0 if m >= 5 else 2.0 if m >= 2 else 1.0) * 10 ** k


def auto_increment(df) -> float:
    """A strain-increment norm that draws the largest envelope at about a quarter of the smallest stress radius."""
    radius = np.hypot(df["sig_a"].to_numpy(), SQRT2 * df["sig_r"].to_numpy()).min()
    return nice_increment(0.25 * radius / max(df["response"].max(), 1e-300))


def envelope_figure(df, increment: float | None = None, title: str = ""):
    """Response envelopes in the Rendulic plane (σ_a, √2 σ_r): the stress reached from each state by strain increments
    of norm ``increment`` in every direction D(α); one colour per model, every state (point) of ``df`` drawn."""
    plt = _plt()
    inc = auto_increment(df) if increment is None else float(increment)
    fig, ax = plt.subplots(figsize=(7.2, 6.6))
    keys = ["point"] if "point" in df else []
    seen = set()
    for k, (model, g) in enumerate(df.groupby("model", sort=False)):
        st = _style(model, k)
        for _, h in (g.groupby(keys, sort=False) if keys else [(None, g)]):
            x0, y0 = float(h["sig_a"].iloc[0]), SQRT2 * float(h["sig_r"].iloc[0])
            x = x0 + inc * h["rendulic_x"].to_numpy()
            y = y0 + inc * h["rendulic_y"].to_numpy()
            ax.plot(np.r_[x, x[:1]], np.r_[y, y[:1]], lw=1.4, label=None if model in seen else model, **st)
            ax.plot([x[0]], [y[0]], marker=">", ms=5, **st)  # α = 0: axial compression at fixed radial strain
            ax.plot([x0], [y0], marker="o", ms=4, color="k")
            seen.add(model)
    # the window: the envelopes and their states (equal scales on both axes, as the Rendulic plane is isometric)
    xs = np.concatenate([ln.get_xdata() for ln in ax.lines])
    ys = np.concatenate([ln.get_ydata() for ln in ax.lines])
    pad = 0.08 * max(np.ptp(xs), np.ptp(ys), 1e-9)
    x0, x1, y0, y1 = xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad
    # the isotropic axis y = √2 x inside the window: the window reaches to the axis point nearest its centre
    t = (0.5 * (x0 + x1) + SQRT2 * 0.5 * (y0 + y1)) / 3.0
    room = max(pad, 0.2 * max(x1 - x0, y1 - y0))  # a stretch of the axis, not a corner
    x0, x1, y0, y1 = min(x0, t - room), max(x1, t + room), min(y0, SQRT2 * t - room), max(y1, SQRT2 * t + room)
    t = np.array([min(x0, y0 / SQRT2), max(x1, y1 / SQRT2)])
    ax.plot(t, SQRT2 * t, ls=":", lw=0.9, color="0.5", label="isotropic axis σ_a = σ_r")
    seen_t = 0.5 * (max(x0, y0 / SQRT2) + min(x1, y1 / SQRT2))  # the middle of its stretch in the window
    ax.text(seen_t, SQRT2 * seen_t, " isotropic axis ", rotation=math.degrees(math.atan(SQRT2)), fontsize=7,
            color="0.4", ha="center", va="bottom", rotation_mode="anchor")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set(xlabel="axial stress σ_a [kPa]", ylabel="√2 × radial stress σ_r [kPa]")
    ax.grid(True, alpha=0.3)
    from ..plot import _legend, place_legends

    _legend(ax, fontsize=9)
    ax.set_title((title + "\n" if title else "") +
                 f"response envelopes: stress after strain increments |Δε| = {inc:g} in every direction "
                 "(▶ α = 0: axial compression)", fontsize=9)
    fig.tight_layout()
    place_legends(fig)
    return fig


def _key_unit(key: str, test=None) -> str:
    """The unit of a sweep key ("" for none; the option's declaration, or the parameter's; ``test``: the lab test or
    its name)."""
    from ..tests_lab.catalog import TESTS
    from ..tests_lab.units import key_unit

    lab = test if hasattr(test, "inputs") else TESTS.get(test, TESTS["triaxial"])
    unit = key_unit(lab, key)
    return "" if unit == "-" else unit


def key_label(key: str, test=None) -> str:
    """A sweep key with its unit."""
    unit = _key_unit(key, test)
    return f"{key} [{unit}]" if unit else key


#: up to this many points a sweep's curves get one legend entry each; beyond, a colour bar over one key
LEGEND_POINTS = 12


def _point_values(long, keys: list[str]) -> dict:
    """point -> its values of the keys (read off its first row)."""
    first = long.groupby("point", sort=True).head(1)
    return {int(r["point"]): tuple(r[k] for k in keys) for _, r in first.iterrows()}


def _value_text(v) -> str:
    return f"{v:.4g}" if isinstance(v, (float, np.floating)) else str(v)


def point_colours(long, axes: list, test) -> tuple[dict, object]:
    """The colour of every point of a sweep, keyed by what was swept: ({point: colour}, key) where key is
    ``("legend", {point: "p0 = 50 kPa, hs = 1000 MPa"})`` for up to LEGEND_POINTS points, else ``("colorbar",
    ScalarMappable, label)`` over the first numeric key (log-scaled when its values span more than a decade), the
    other keys named in the label."""
    import matplotlib as mpl

    keys = [a.key for a in axes]
    values = _point_values(long, keys) if keys else {}
    points = sorted(values)
    cmap = mpl.colormaps["viridis"]
    if len(points) <= LEGEND_POINTS:
        colours = {pt: cmap(i / max(len(points) - 1, 1)) for i, pt in enumerate(points)}
        labels = {pt: ", ".join(f"{k} = {_value_text(v)}" + (f" {u}" if (u := _key_unit(k, test)) else "")
                                for k, v in zip(keys, values[pt])) for pt in points}
        return colours, ("legend", labels)
    j = next((i for i, k in enumerate(keys) if all(isinstance(values[pt][i], (int, float, np.number))
                                                  and not isinstance(values[pt][i], bool) for pt in points)), None)
    if j is None:  # no numeric key: colour by point index
        norm = mpl.colors.Normalize(0, len(points) - 1)
        colours = {pt: cmap(norm(i)) for i, pt in enumerate(points)}
        return colours, ("colorbar", mpl.cm.ScalarMappable(norm, cmap), f"point (keys: {', '.join(keys)})")
    x = np.array([float(values[pt][j]) for pt in points])
    log = x.min() > 0 and x.max() > 10 * x.min()
    norm = (mpl.colors.LogNorm if log else mpl.colors.Normalize)(x.min(), x.max() if x.max() > x.min() else x.min() + 1)
    colours = {pt: cmap(norm(v)) for pt, v in zip(points, x)}
    others = [k for i, k in enumerate(keys) if i != j]
    label = key_label(keys[j], test) + (f" (also swept: {', '.join(others)})" if others else "")
    return colours, ("colorbar", mpl.cm.ScalarMappable(norm, cmap), label)


def _colour_key(fig, ax, key, handles: list) -> None:
    """Draw the key of the point colours: a legend of the points (beside the model line styles) or a colour bar."""
    from ..plot import _legend

    _legend(ax, handles=handles, fontsize=7)
    if key[0] == "colorbar":
        bar = fig.colorbar(key[1], ax=ax, pad=0.02)
        bar.set_label(key[2], fontsize=8)


def envelope_sweep_title(long, axes: list, metadata: dict | None = None) -> str:
    """What an envelope sweep probed: the models, their material (resolved as the runs resolved it) and the range of
    states."""
    from ..plot import on_materials
    from ..tests_lab.common import model_specs, resolve_materials

    models = list(dict.fromkeys(long["model"]))
    mats, _ = resolve_materials(model_specs(models), (metadata or {}).get("base_options", {}).get("material"))
    who = on_materials(mats) if "material" not in [a.key for a in axes] else f"{', '.join(models)} (material swept)"
    return (f"envelope sweep over {', '.join(a.key for a in axes)}: {who}; σ_a = {_values_text(long['sig_a'])} kPa, "
            f"σ_r = {_values_text(long['sig_r'])} kPa, e = {_values_text(long['e'])}")


def sweep_figure(test: str, long, summary, axes: list, metadata: dict | None = None, increment=None):
    """Sweep overview: every point's curve, coloured by its swept values (a legend of the points, or a colour bar
    over a key), one line style per model; and a headline number against the first numeric key — one line per model
    and value of the other grid keys (markers only where keys are random samples). The title names each model's
    material and start, read off the table. Envelope sweeps: :func:`envelope_figure` (``increment``: its strain
    increment)."""
    from matplotlib.lines import Line2D

    keys = [a.key for a in axes]
    if test == "envelope":
        return envelope_figure(long, increment, envelope_sweep_title(long, axes, metadata))
    if test == "dss" and "N_liq" in summary and any(k in ("csr", "tau_amplitude") for k in keys):
        return csr_n_figure(long, summary, axes, metadata)
    plt = _plt()
    from ..plot import STOP_MARKER, SHORT_CURVE, _legend, place_legends, top_legend

    fig, ax = plt.subplots(1, 2, figsize=(13.5, 5.0))
    xcol, ycol, head = {"triaxial": ("eps_a", "q", "q_max"), "oedometer": ("sig_a", "e", "e_end"),
                        "cyclic": ("eps_a", "q", "p_end"),
                        "dss": ("gamma", "tau", "N_liq" if "N_liq" in summary else "tau_max")}[test]
    colours, key = point_colours(long, axes, test) if len(long) else ({}, ("legend", {}))
    models = list(dict.fromkeys(long["model"])) if len(long) else []
    styles = ["-", "--", ":", "-."]
    xl, fx = label(xcol)
    yl, fy = label(ycol)
    stopped: dict = {}  # model -> {limit: runs}
    for m_i, model in enumerate(models):
        g = long[long["model"] == model]
        for point, h in g.groupby("point", sort=True):
            kw = dict(marker="o", ms=3) if len(h) < SHORT_CURVE else {}
            ax[0].plot(fx * h[xcol], fy * h[ycol], lw=0.8, ls=styles[m_i % len(styles)], color=colours[int(point)],
                       **kw)
            if "status" in h and h["status"].iloc[-1] == "limit":
                ax[0].plot(fx * h[xcol].iloc[-1:], fy * h[ycol].iloc[-1:], color=colours[int(point)], **STOP_MARKER)
                reason = _limit_reason(summary, int(point), model)
                stopped.setdefault(model, {}).setdefault(reason, 0)
                stopped[model][reason] += 1
    handles = [Line2D([], [], ls=styles[i % len(styles)], color="k", label=m) for i, m in enumerate(models)]
    if stopped:
        text = "; ".join(f"{m}: " + ", ".join(f"{r} ({n} of {int((summary['model'] == m).sum())})"
                                              for r, n in by.items()) for m, by in stopped.items())
        handles.append(Line2D([], [], color="0.5", label=f"where a run stopped at its named limit — {text}",
                              **STOP_MARKER))
    points = []
    if key[0] == "legend":
        points = [Line2D([], [], color=colours[pt], lw=2, label=text) for pt, text in key[1].items()]
    ax[0].set(xlabel=xl, ylabel=yl, title=f"{test}: every point")
    if test == "oedometer":
        from ..plot import _log_axis

        _log_axis(ax[0])
    if key[0] == "colorbar":
        bar = fig.colorbar(key[1], ax=ax[0], pad=0.02)
        bar.set_label(key[2], fontsize=8)
    key_x = next((a.key for a in axes if a.key in summary and np.issubdtype(summary[a.key].dtype, np.number)), None)
    if key_x is not None and head in summary and len(summary):
        random = any(a.is_random for a in axes)
        others = [a.key for a in axes if a.key != key_x and not a.is_random]
        groups = summary.groupby(["model"] + others, sort=False)
        seen: dict = {}
        for k, (ident, g) in enumerate(groups):
            ident = ident if isinstance(ident, tuple) else (ident,)
            name = ident[0] + "".join(f", {o} = {_value_text(v)}" + (f" {u}" if (u := _key_unit(o, test)) else "")
                                      for o, v in zip(others, ident[1:]))
            g = g.sort_values(key_x)
            j = seen[ident[0]] = seen.get(ident[0], -1) + 1  # one colour per model, a line style per other value
            st = _style(ident[0], models.index(ident[0]) if ident[0] in models else k)
            ax[1].plot(g[key_x], g[head], marker="osD^v<>"[j % 7], ms=4, lw=0.9,
                       ls="none" if random else styles[j % len(styles)], label=name if len(groups) <= 12 else None,
                       **st)
        hl = {"q_max": "peak deviator stress q_max [kPa]", "e_end": "void ratio at the end e [-]",
              "p_end": "mean effective stress at the end p [kPa]", "tau_max": "peak shear stress τ_max [kPa]",
              "N_liq": "cycles to liquefaction N_liq [-] (0: not reached)"}[head]
        ax[1].set(xlabel=key_label(key_x, test), ylabel=hl, title=f"{head} against {key_x}")
        if len(groups) <= 12:
            _legend(ax[1], fontsize=8)
    else:
        ax[1].set_axis_off()
        if key_x is not None and (metadata or {}).get("numbers") is False:  # said, not left blank
            ax[1].text(0.5, 0.5, f"{head} against {key_x}: not made\n(the sweep ran with --no-numbers; --numbers or "
                       "--summary makes the headline numbers)", ha="center", va="center", fontsize=9,
                       transform=ax[1].transAxes, color="0.3")
    for a in ax:
        a.grid(True, alpha=0.3)
    what = {"dss": "DSS"}.get(test, test)
    title = f"{what} sweep over {', '.join(keys)}: {start_text(long, metadata)}"
    fig.suptitle(title, fontsize=9)
    if len(points) + len(handles) > 8:  # the points' colours above the panels, the models' styles in the panel
        _legend(ax[0], handles=handles, fontsize=7)
        top_legend(fig, points, [h.get_label() for h in points], title, ncol=4, fontsize=7)
    else:
        _legend(ax[0], handles=handles + points, fontsize=7)
        fig.tight_layout()
        place_legends(fig)
    return fig


def _limit_reason(summary, point: int, model: str) -> str:
    """The named limit a sweep point's run stopped at (the summary's ``reason``)."""
    if "reason" not in summary:
        return "a limit"
    row = summary[(summary["point"] == point) & (summary["model"] == model)]
    return str(row["reason"].iloc[0]) if len(row) and isinstance(row["reason"].iloc[0], str) else "a limit"


def _values_text(values, fmt: str = "g") -> str:
    vals = sorted(set(float(f"{v:.6g}") for v in values))
    return f"{vals[0]:{fmt}}" if len(vals) == 1 else f"{vals[0]:{fmt}} … {vals[-1]:{fmt}}"


def sweep_materials(long) -> dict:
    """model -> the material it ran with in a sweep (the table's ``material`` column; a model whose points ran on
    different materials — a swept material — is left out: then each point names its own)."""
    if "material" not in long:
        return {}
    out = {}
    for model, g in long.groupby("model", sort=False):
        mats = g["material"].unique()
        if len(mats) == 1:
            out[model] = str(mats[0])
    return out


def start_text(long, metadata: dict | None = None) -> str:
    """Per model what its points started from (read off the table's first rows): material, e0, and p0 (isotropic
    starts), σ_a0 and σ_r0 (axisymmetric ones) or σ_v0 and K0 (DSS)."""
    materials = sweep_materials(long)
    parts = []
    for model, g in long.groupby("model", sort=False):
        first = g.groupby("point", sort=False).head(1)
        mat = f"{materials[model]}, " if model in materials else ""
        if "sig_v" in first:
            start = (f"σ_v0 = {_values_text(first['sig_v'])} kPa, "
                     f"K0 = {_values_text(first['sig_h'] / first['sig_v'], '.3g')}")
        elif np.allclose(first["sig_a"], first["sig_r"]):
            start = f"p0 = {_values_text(first['p'])} kPa"
        else:
            start = f"σ_a0 = {_values_text(first['sig_a'])} kPa, σ_r0 = {_values_text(first['sig_r'])} kPa"
        parts.append((model, f"{mat}e0 = {_values_text(first['e'])}, {start}"))
    texts = list(dict.fromkeys(t for _, t in parts))  # models that share their start are named together
    return "; ".join(f"{', '.join(m for m, t in parts if t == text)} ({text})" for text in texts)


def csr_n_figure(long, summary, axes: list, metadata: dict | None = None):
    """The CSR–N sweep preset of cyclic DSS (``gshlab sweep dss --cyclic --undrained --grid csr=...``): the double
    amplitude γ_DA against the cycle of every point (coloured by its swept values), and cycles to liquefaction against
    CSR — one line per model and value of the other grid keys; points that did not liquefy are shown at the cycles
    they ran (``csr_n_axes``). Each model's material and start are read off the table."""
    from matplotlib.lines import Line2D

    from ..plot import csr_n_axes
    from ..tests_lab.metrics import GAMMA_DA_LIQUEFIED, RU_LIQUEFIED, dss_cycle_metrics

    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(13.5, 5.2))
    colours, key = point_colours(long, axes, "dss")
    models = list(dict.fromkeys(long["model"])) if len(long) else []
    styles = ["-", "--", ":", "-."]
    for (point, model), h in long.groupby(["point", "model"], sort=True):
        m = dss_cycle_metrics(h)
        ax[0].plot(m["cycle"], 100.0 * m["gamma_da"], lw=0.9, marker="o", ms=2,
                   ls=styles[models.index(model) % len(styles)], color=colours[int(point)])
    criterion = f"γ_DA ≥ {100 * GAMMA_DA_LIQUEFIED:g} %"
    line = ax[0].axhline(100.0 * GAMMA_DA_LIQUEFIED, ls="--", lw=0.9, color="0.4", label=criterion)
    handles = ([Line2D([], [], ls=styles[i % len(styles)], color="k", label=m) for i, m in enumerate(models)]
               if len(models) > 1 else []) + [line]
    if key[0] == "legend":
        handles += [Line2D([], [], color=colours[pt], lw=2, label=text) for pt, text in key[1].items()]
    ax[0].set_yscale("log")
    ax[0].set(xlabel="cycle N [-]", ylabel="double amplitude γ_DA [%]", title="every point")
    _colour_key(fig, ax[0], key, handles)
    ax[0].grid(True, alpha=0.3)
    keys = [a.key for a in axes]
    others = [k for k in keys if k not in ("csr", "tau_amplitude")]
    points = []
    for _, r in summary.iterrows():
        csr = float(r["csr"]) if "csr" in keys else float(r["tau_amplitude"]) / float(r["sig_v0"])
        group = r["model"] + "".join(f", {o} = {r[o]}" for o in others)
        note = (f"not liquefied in {int(r['cycles_done'])} cycles" if r.get("status", "ok") == "ok"
                else f"stopped: {r['reason']} (cycle {int(r['cycles_done'])})")
        points.append({"group": group, "model": r["model"], "csr": csr, "liquefied": bool(r["liquefied"]),
                       "N_liq": int(r["N_liq"]), "cycles_done": int(r["cycles_done"]), "note": note})
    csr_n_axes(ax[1], points)
    ax[1].set_title(f"cycles to liquefaction ({criterion} or r_u ≥ {RU_LIQUEFIED:g}) against CSR")
    ax[1].grid(True, alpha=0.3, which="both")
    kind = "undrained" if "u_pore" in long else "drained"
    fig.suptitle(f"{kind} cyclic DSS over {', '.join(keys)}: {start_text(long, metadata)}", fontsize=9)
    fig.tight_layout()
    from ..plot import place_legends

    place_legends(fig)
    return fig


def _axis(col: str, tests: list, measure: str = "logarithmic") -> tuple[str, float]:
    """Axis label and factor; strains in % or, for small-strain cycles, in 10⁻⁴ (by the measured values), labelled
    with their measure."""
    from ..plot import _strain_unit

    text, unit, f = LABELS.get(col, (col, "", 1.0))
    if unit == "%":
        f, unit = _strain_unit(np.concatenate([t["measured"][col].to_numpy(float) for t in tests
                                               if col in t["measured"]] or [np.zeros(1)]))
        return f"{text}, {measure} {unit}", f
    return (f"{text} [{unit}]" if unit else text), f


def _in_measure(col: str, measure: str):
    """gshlab's (logarithmic) values of ``col`` in ``measure``: an engineering normal strain is 1 − exp(−ε)."""
    from ..tests_lab.tables import NORMAL_STRAINS

    if measure == "engineering" and col in NORMAL_STRAINS:
        return lambda v: -np.expm1(-np.asarray(v, float))
    return lambda v: np.asarray(v, float)


#: the x axis of each test kind's panels
CALIBRATION_X = {"triaxial": "eps_a", "oedometer": "sig_a", "cyclic": "eps_a"}


def _panel_column(kind: str, col: str) -> str:
    """The y of the panel a fitted column is drawn in: cycles fitted on ε_a draw q–ε_a loops; an oedometer's
    ε_a is drawn as e (1 + e = (1 + e₀) exp(−ε_a) at zero lateral strain), so that every oedometer shares e–log σ_a."""
    if kind == "cyclic" and col == "eps_a":
        return "q"
    if kind == "oedometer" and col == "eps_a":
        return "e"
    return col


def _measured(t: dict, ycol: str):
    """The measured points of test ``t`` in the panel of ``ycol`` (None if it has none there)."""
    m = t["measured"]
    if ycol in m:
        return m[ycol]
    if ycol == "e" and t["kind"] == "oedometer" and "eps_a" in m:
        return (1.0 + t["e0"]) * np.exp(-m["eps_a"]) - 1.0
    return None


def calibration_figure(tests: list, title: str = ""):
    """Measured points against fitted (solid) and initial (dashed) curves: one panel per test kind and fitted column
    (q–ε_a, ε_v–ε_a, e–log σ_a, ...), each showing the tests fitted there, one colour per test, the test names in
    the legend.

    ``tests``: dicts with ``name``, ``kind``, ``columns`` (fitted), ``e0``, ``measured``, ``fitted`` and ``initial``
    (DataFrames in gshlab's names and units, or None), ``strain_measure`` (the file's: a panel whose tests all come
    from files of engineering strains draws its strains so, as the files have them; otherwise logarithmic, as
    gshlab computes them — the axis says which).
    """
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.ticker import LogLocator

    from ..plot import _log_axis

    panels: dict[tuple[str, str], list] = {}
    for t in tests:
        for col in t["columns"]:
            members = panels.setdefault((t["kind"], _panel_column(t["kind"], col)), [])
            if t not in members:
                members.append(t)
    ncols = min(len(panels), 3)
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.0 * ncols, 4.1 * nrows + 0.7), squeeze=False)
    colors = plt.get_cmap("tab10")
    color = {t["name"]: colors(i % 10) for i, t in enumerate(tests)}
    for a, ((kind, ycol), mine) in zip(axes.flat, panels.items()):
        xcol = CALIBRATION_X[kind]
        measure = "engineering" if all(t.get("strain_measure") == "engineering" for t in mine) else "logarithmic"
        gx, gy = _in_measure(xcol, measure), _in_measure(ycol, measure)
        xl, fx = _axis(xcol, mine, measure)
        yl, fy = _axis(ycol, mine, measure)
        for t in mine:
            c = color[t["name"]]
            y = _measured(t, ycol)
            if y is not None:
                a.plot(fx * gx(t["measured"][xcol]), fy * gy(y), ls="none", marker="o", ms=3.5, mfc="none", mew=0.9,
                       color=c)
            for frame, style in ((t.get("initial"), dict(ls="--", lw=0.9, alpha=0.6)),
                                 (t.get("fitted"), dict(ls="-", lw=1.5))):
                if frame is not None and ycol in frame:
                    a.plot(fx * gx(frame[xcol]), fy * gy(frame[ycol]), color=c, **style)
        if kind == "oedometer":
            _log_axis(a)
            x = np.concatenate([t["measured"][xcol].to_numpy(float) for t in mine])
            if x.max() > 4.0 * x.min():  # more than a factor 4: 1-2-5 ticks
                a.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        a.set(xlabel=xl, ylabel=yl, title=f"{kind}: {yl.split(' [')[0].split(',')[0]}")
        a.grid(True, alpha=0.3)
    for a in list(axes.flat)[len(panels):]:
        a.set_axis_off()
    handles = [Line2D([], [], color=color[t["name"]], marker="o", mfc="none", ls="-", label=t["name"]) for t in tests]
    handles += [Line2D([], [], color="k", marker="o", mfc="none", ls="none", label="measured"),
                Line2D([], [], color="k", ls="-", label="fitted"),
                Line2D([], [], color="k", ls="--", lw=0.9, alpha=0.6, label="start values")]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8), fontsize=8.5, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.06 if nrows == 1 else 0.035, 1, 1))
    return fig


# ---------------------------------------------------------------------------------------------- lab runs
def describe(test, run) -> tuple[str, dict]:
    """(figure title, {model: legend label}): the test and its path, the material(s), the start (e0 and p0, or σ_a0,
    σ_r0 and K0) — once when every model shares it, else per model — and where a model stopped."""
    o = run.options
    kind = test.name
    if kind == "triaxial":
        what = (f"{'drained' if o['drained'] else 'undrained'}{' constant-p' if o['constant_p'] else ''} triaxial "
                f"{'compression' if o['compression'] else 'extension'} to |ε_a| = {100 * o['axial_strain']:g} %")
    elif kind == "oedometer":
        levels = [run.results[0].start.sigma[0], o["sigma_max"], o["unload_to"], o["reload_to"]]
        what = "oedometer, σ_a " + " → ".join(f"{x:g}" for x in levels if x is not None) + " kPa"
    elif kind == "cyclic":
        amp = (f"ε_a amplitude {o['amplitude']:g}" if o["control"] == "strain" else
               f"q amplitude {o['q_amplitude']:g} kPa")
        what = f"{'drained' if o['drained'] else 'undrained'} cyclic triaxial, {amp}, {o['cycles']} cycles"
    else:
        what = str(o.get("name") or "path")
    from ..plot import on_materials

    models = [r.model.label for r in run.results]
    who = on_materials({r.model.label: r.model.material for r in run.results})
    starts = {r.model.label: _start_text(r.start) for r in run.results}
    if len(set(starts.values())) == 1:
        title = f"{what}\n{who}; {next(iter(starts.values()))}"
    else:
        title = f"{what}\n{who}; " + "; ".join(f"{m}: {starts[m]}" for m in models)
    legend = {}
    for r in run.results:
        text = r.model.label
        if r.stopped is not None:
            text += f": stopped at {r.stopped.reason}" + (f" in cycle {r.cycle[-1]}" if r.cycle[-1] else "")
        legend[r.model.label] = text
    return title, legend


def _start_text(start) -> str:
    sig = start.sigma
    sa, sr = float(sig[0]), 0.5 * float(sig[1] + sig[2])
    if abs(sa - sr) <= 1e-9 * max(abs(sa), 1.0) and not any(sig[3:]):
        return f"e0 = {start.e0:g}, p0 = {sa:g} kPa"
    return f"e0 = {start.e0:g}, σ_a0 = {sa:g} kPa, σ_r0 = {sr:g} kPa (K0 = {sr / sa:.3g})"


def lab_figure(test, run, df, tables, settings):
    """The figure of a run, in the layout its test declares (with the comparison table as a panel for ``compare``)."""
    from .. import plot

    values = run.options if hasattr(run, "options") else {}
    kind = test.figure
    table = tables.get("metrics")
    stops = {r.model.label: r.stopped.reason for r in getattr(run, "results", ())
             if getattr(r, "stopped", None) is not None}
    if kind in ("axisym", "oedometer", "cyclic"):
        title, legend = describe(test, run)
    if kind == "axisym":
        from ..tests_lab.probes import limit_lines

        shear = plot.shear_frame(run) if test.name == "run" else None
        if shear is not None:
            return plot.shear_figure(shear, title, legend, stops)
        turns = None
        if getattr(run, "numbers", None) == "triaxial":
            turns = {r.model.label: (v["p_pt"], v["q_pt"]) for r in run.results
                     for v in [run.numbers_of(r)[0]] if "p_pt" in v}
        return plot.axisym_figure(df, title, limit_lines(run), legend, table, stops, turns)
    if kind == "oedometer":
        return plot.oedometer_figure(df, title, legend, table, stops)
    if kind == "cyclic":
        from ..tests_lab.metrics import cycle_metrics

        metrics = tables.get("table")
        return plot.cyclic_figure(df, cycle_metrics(df) if metrics is None else metrics, title, legend, table, stops)
    if kind == "dss":
        from ..tests_lab.dss import describe as describe_dss
        from ..tests_lab.metrics import GAMMA_DA_LIQUEFIED, RU_LIQUEFIED

        title, legend = describe_dss(run)
        return plot.dss_figure(df, tables["table"], title, legend, values["control"],
                               (GAMMA_DA_LIQUEFIED, RU_LIQUEFIED), table, stops)
    if kind == "moduli":
        return plot.moduli_figure(df, "small-strain moduli: " + _probe_text(run))
    if kind == "yield":
        first = {(r["model"], r["surface"], r["p"]): r["first_at_lode_deg"] for r in run.meta["surfaces"]}
        return plot.yield_figure(df, run.extras["arrows"], "limit surfaces: " + _probe_text(run), first)
    if kind == "rates":
        return plot.rates_figure(df, run.extras["envelopes"], run.extras["states"], run.meta["operators"],
                                 "rate forms, each envelope "
                                 "divided by its own stiffness: " + _probe_text(run))
    if kind == "envelope":
        return envelope_figure(df, settings.get("increment"), _envelope_text(run))
    raise AssertionError(f"unknown figure layout {kind!r}")


def _probe_text(run) -> str:
    """Material and void ratio of a probe (every model of one probe shares them)."""
    meta = run.metadata()
    es = sorted(set(float(x) for x in run.frame()["e"]))
    return f"{', '.join(meta['models'])} on {meta['material']}, e = {', '.join(f'{x:g}' for x in es)}"


def _envelope_text(run) -> str:
    """The probed state and material of an envelope run."""
    o = run.options
    states = {f"σ_a = {env.sigma[0]:g}, σ_r = {0.5 * (env.sigma[1] + env.sigma[2]):g} kPa, e = {env.e:g}"
              for env in run.envelopes}
    return f"{', '.join(env.model.label for env in run.envelopes)} on {o['material']} at {'; '.join(sorted(states))}"
