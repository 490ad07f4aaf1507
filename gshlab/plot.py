"""Figures an engineer would put in a report: every model on one figure, units on every axis.

matplotlib is imported here only (Agg backend, no screen needed); nothing else in gshlab needs it.
"""
from __future__ import annotations

import math

import numpy as np

from .io import atomic_write

STYLE = {"gsh": dict(color="#1f77b4"), "vw": dict(color="#d62728"), "vw+igs": dict(color="#ff7f0e"),
         "kolymbas": dict(color="#2ca02c"), "elastic": dict(color="#7f7f7f"), "hypoelastic": dict(color="#9467bd")}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _style(model: str, k: int) -> dict:
    if model in STYLE:
        return dict(STYLE[model])
    palette = ["#8c564b", "#e377c2", "#17becf", "#bcbd22", "#9467bd"]
    return {"color": palette[k % len(palette)]}


def _strain_unit(values) -> tuple[float, str]:
    """Factor and unit for a strain axis: % for ordinary tests, 10⁻⁴ for small-strain cycles."""
    m = float(np.nanmax(np.abs(values))) if len(values) else 0.0
    return (1e4, "[10⁻⁴]") if 0.0 < m < 1e-3 else (100.0, "[%]")


def save(fig, path) -> None:
    """Write the figure atomically (PNG, or whatever the suffix says)."""
    suffix = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else "png"
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=suffix, dpi=120, bbox_inches="tight")
    _plt().close(fig)


def _log_axis(a, axis: str = "x", wide: bool = False) -> None:
    """Log scale with plain numbers as tick labels, at least three of them whatever the range: the 1-2-5 (``wide``:
    1-2-5 first) or 1-1.5-2-3-5-7 values of each decade, then every integer multiple, and for ranges too narrow for
    those a linear set of round numbers. Call it after the data is drawn (the ticks follow the data's range)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullFormatter, NullLocator

    ax = a.xaxis if axis == "x" else a.yaxis
    (a.set_xscale if axis == "x" else a.set_yscale)("log")
    a.autoscale_view()
    data = np.concatenate([np.asarray(ln.get_xdata() if axis == "x" else ln.get_ydata(), float) for ln in a.lines]
                          or [np.ones(1)])
    held = _held_range(data[np.isfinite(data) & (data > 0)])
    if held:
        (a.set_xlim if axis == "x" else a.set_ylim)(*held)
    lo, hi = sorted(a.get_xlim() if axis == "x" else a.get_ylim())
    sets = [(1.0, 2.0, 5.0), (1.0, 1.5, 2.0, 3.0, 5.0, 7.0), tuple(float(k) for k in range(1, 10))]
    if not wide:
        sets = sets[1:] + sets[:1]
    ticks = []
    if lo > 0 and hi > lo:
        decades = range(int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi))) + 1)
        fig = a.figure
        room = (a.get_position().width * fig.get_figwidth() if axis == "x" else
                a.get_position().height * fig.get_figheight())  # inches for the labels

        def fits(ts) -> bool:  # labels of ~10 pt side by side (x) or stacked (y) without touching
            need = sum(0.085 * len(f"{t:g}") + 0.12 for t in ts) if axis == "x" else 0.22 * len(ts)
            return need <= 0.9 * room

        for subs in sets:
            ticks = [m * 10.0 ** d for d in decades for m in subs if lo <= m * 10.0 ** d <= hi]
            if 3 <= len(ticks) <= 12 and fits(ticks):
                break
        if len(ticks) < 3:
            ticks = [t for t in MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi) if lo <= t <= hi]
        per_decade = [10.0 ** d for d in decades if lo <= 10.0 ** d <= hi]
        if len(ticks) > 12 or (not fits(ticks) and len(per_decade) >= 3):  # many decades: one label per decade
            ticks = per_decade
    ax.set_major_locator(FixedLocator(ticks))
    ax.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_minor_locator(NullLocator())
    ax.set_minor_formatter(NullFormatter())


def _held_range(values):
    """(low, high) = the value ±5 % (at least ±1) when the values' spread is round-off (a held quantity), else None."""
    v = np.asarray(values, float)
    if not v.size:
        return None
    mid = 0.5 * (v.max() + v.min())
    if np.ptp(v) > 1e-6 * max(abs(mid), 1.0):
        return None
    half = min(max(0.05 * abs(mid), 1.0), 0.5 * abs(mid)) if mid > 0 else max(0.05 * abs(mid), 1.0)
    return mid - half, mid + half


def _layout(nrows: int, ncols: int, figsize, table=None):
    """Figure and axes (as ``plt.subplots`` gives them), with a panel below for the comparison ``table`` of
    ``gshlab compare`` (long format) when there is one."""
    plt = _plt()
    if table is None:
        fig, ax = plt.subplots(nrows, ncols, figsize=figsize)
        return fig, ax
    from .tests_lab.units import comparison_cells

    import textwrap

    header, rows, notes = comparison_cells(table)
    # notes wrapped to the figure's width (a long reason would otherwise widen the saved figure)
    notes = [textwrap.fill(n, int(17 * figsize[0]), subsequent_indent="  ") for n in notes]
    extra = 0.22 * (len(rows) + 1) + 0.16 * sum(n.count("\n") + 1 for n in notes) + 0.3
    fig = plt.figure(figsize=(figsize[0], figsize[1] + extra))
    gs = fig.add_gridspec(nrows + 1, ncols, height_ratios=[figsize[1] / nrows] * nrows + [extra])
    axes = np.array([[fig.add_subplot(gs[i, j]) for j in range(ncols)] for i in range(nrows)])
    tax = fig.add_subplot(gs[nrows, :])
    tax.set_axis_off()
    tax.set_label("comparison table")
    if rows:
        widths = np.array([max(len(str(r[k])) for r in [header] + rows) for k in range(len(header))], float)
        t = tax.table(cellText=rows, colLabels=header, loc="upper center", cellLoc="right",
                      colWidths=list(widths / widths.sum()), bbox=(0.0, 1.0 - 0.22 * (len(rows) + 1) / extra, 1.0,
                                                                   0.22 * (len(rows) + 1) / extra))
        t.auto_set_font_size(False)
        t.set_fontsize(8)
        for (r, c), cell in t.get_celld().items():
            cell.set_linewidth(0.3)
            if c < 2:
                cell.set_text_props(ha="left")
            if r == 0:
                cell.set_text_props(weight="bold")
    if notes:
        tax.text(0.0, 0.0, "\n".join(notes), fontsize=7, va="bottom", transform=tax.transAxes)
    return fig, (axes[0] if nrows == 1 else axes)


def _finish(fig, axes, title: str = "", key=None):
    """Grid, title, layout, legends placed off the curves. ``key``: the panel whose legend (the models, ✕ where one
    stopped) becomes one legend above the panels, with the note of every curve that ran off its panel."""
    for a in axes:
        a.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=11)
    if key is None:
        fig.tight_layout()
        place_legends(fig)
        return fig
    handles, labels = key.get_legend_handles_labels()
    if key.get_legend() is not None:
        key.get_legend().remove()
    for h, note in getattr(fig, "_gshlab_runaways", {}).values():
        handles.append(h)
        labels.append(note)
    top_legend(fig, handles, labels, title)
    return fig


def top_legend(fig, handles, labels, title: str = "", ncol: int = 2, fontsize: float = 8) -> None:
    """One legend above the panels, just below the title, and the panels laid out below it (measured, so whatever
    the figure's height and the lines of title and legend)."""
    renderer = fig.canvas.get_renderer()
    h = fig.bbox.height
    top = 1.0 - 4.0 / h
    if fig._suptitle is not None:
        top = fig._suptitle.get_window_extent(renderer).y0 / h - 3.0 / h
    if labels:
        leg = fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, top),
                         ncol=min(len(labels), ncol), fontsize=fontsize, frameon=False)
        top = leg.get_window_extent(renderer).y0 / h
    want = top - 4.0 / h
    rect = [0.0, 0.0, 1.0, want]
    fig.tight_layout(rect=rect)
    # tight_layout leaves room for the title on its own: move the rect so that the panels meet the legend
    reached = max(a.get_tightbbox(renderer).y1 for a in fig.axes if a.get_visible()) / h
    if abs(want - reached) * h > 2.0:
        rect[3] = min(1.0, rect[3] + want - reached)
        fig.tight_layout(rect=rect)
    place_legends(fig, tuple(rect))


# ---------------------------------------------------------------------------------------------- report-grade curves
#: a curve of fewer rows than this is drawn with a marker at every row (a run that stopped after a step or two)
SHORT_CURVE = 6
#: a model whose values on an axis reach this many times those of every other model of the panel runs away: the
#: axis is held to the others' range and the runaway curve marked where it leaves it
RUNAWAY = 20.0
STOP_MARKER = dict(marker="X", ms=8, ls="none", mec="k", mew=0.6, zorder=6)


def curve(a, x, y, model: str, st: dict, stopped: str | None = None, **kw):
    """One model's curve in a panel, tagged with the model (``gid``) for :func:`clip_runaways`: a marker at every
    row where it has fewer than SHORT_CURVE rows; ✕ at its last row where the run stopped at the named limit
    ``stopped``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < SHORT_CURVE:
        kw = {"marker": "o", "ms": 4, **kw}
    a.plot(x, y, gid=model, **st, **kw)
    if stopped and len(x):
        a.plot(x[-1:], y[-1:], gid=f"end:{model}", color=st["color"], **STOP_MARKER)


def stop_key(a, stops: dict) -> None:
    """The legend entry of the ✕ markers (``stops``: model -> the limit it stopped at), when any model stopped: each
    limit and where on this panel's x axis (call it once the axis is labelled)."""
    if not stops:
        return
    sym, unit = _short_label(a.get_xlabel())
    at = {ln.get_gid()[4:]: float(ln.get_xdata()[0]) for ln in a.lines if str(ln.get_gid()).startswith("end:")}
    where = ", ".join(f"{m} ({r}" + (f", {sym} = {_with_unit(at[m], unit)}" if m in at else "") + ")"
                      for m, r in stops.items())
    a.plot([], [], color="0.5", label=f"where a run stopped at its named limit: {where}", **STOP_MARKER)


def _with_unit(v: float, unit: str) -> str:
    """'0.13 %', '−0.94×10⁻⁴' (a unit that is a power of ten multiplies), '33 kPa'."""
    if unit.startswith("10"):
        return f"{_num(v)}×{unit}"
    return f"{_num(v)} {unit}" if unit else _num(v)


def _num(v: float) -> str:
    """3 significant digits, powers of ten written as such (7.0·10⁵, not 7e+05)."""
    if v != 0.0 and not 1e-3 <= abs(v) < 1e5:
        exp = int(math.floor(math.log10(abs(v))))
        sup = str(exp).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
        return f"{v / 10 ** exp:.2g}·10{sup}"
    return f"{v:.3g}"


def _short_label(text: str) -> tuple[str, str]:
    """('q', 'kPa') from an axis label 'deviator stress q [kPa]' (the symbol: the label's last word before its
    unit)."""
    head, _, rest = text.partition(" [")
    unit = rest.split("]", 1)[0] if rest else ""
    words = head.replace("(log)", "").split(" = ")[0].split()
    return (words[-1] if words else "value"), ("" if unit in ("-", "") else unit)


def clip_runaways(a, which: str = "y", factor: float = RUNAWAY) -> list[str]:
    """Keep a panel readable when one model runs away: on each linear axis of ``which`` ("x", "y" or "xy": the
    responses, not the driven strain a model may stop short of) where the values of some models (the curves drawn by
    :func:`curve`) reach ``factor`` times those of all the others (above the last such jump), the axis is held to the
    others' range — unless the others are fewer and all stopped early at a limit (✕); each runaway curve ends at a
    marker (▲▼◀▶) where it leaves the panel, and the figure keeps a note of where and how far it went (the legend
    above the panels shows it, :func:`_finish`). Returns the notes."""
    groups: dict = {}
    for ln in a.lines:
        gid = ln.get_gid()
        if gid and not gid.startswith("end:"):
            groups.setdefault(gid, []).append(ln)
    if len(groups) < 2:
        return []
    stopped = {str(ln.get_gid())[4:] for ln in a.lines if str(ln.get_gid()).startswith("end:")}
    window = [list(a.get_xlim()), list(a.get_ylim())]
    runaway: dict = {}  # model -> the axes (0 = x, 1 = y) it runs away on
    for axis in (0, 1):
        if "xy"[axis] not in which or (a.get_xscale() if axis == 0 else a.get_yscale()) != "linear":
            continue
        values = {}
        for m, lines in groups.items():
            v = np.concatenate([np.asarray(ln.get_xdata() if axis == 0 else ln.get_ydata(), float) for ln in lines])
            v = v[np.isfinite(v)]
            if v.size:
                values[m] = v
        spans = sorted((float(np.abs(v).max()), m) for m, v in values.items())
        cut = next((k for k in range(len(spans) - 1, 0, -1) if spans[k][0] > factor * spans[k - 1][0] > 0.0), None)
        if cut is None:
            continue
        tame = [m for _, m in spans[:cut]]
        if len(tame) <= len(spans) - cut and all(m in stopped for m in tame):
            continue  # the small ones stopped early: they do not set the scale of those that ran on
        lo = min(float(values[m].min()) for m in tame)
        hi = max(float(values[m].max()) for m in tame)
        pad = 0.08 * max(hi - lo, 1e-12 * max(abs(hi), 1.0))
        window[axis] = [lo - pad, hi + pad]
        (a.set_xlim if axis == 0 else a.set_ylim)(lo - pad, hi + pad)
        for _, m in spans[cut:]:
            runaway.setdefault(m, []).append(axis)
    names = (_short_label(a.get_xlabel()), _short_label(a.get_ylabel()))
    (x0, x1), (y0, y1) = window
    notes = []
    for m, axes in runaway.items():
        ln = max(groups[m], key=lambda line: len(line.get_xdata()))
        x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        outside = (x < x0) | (x > x1) | (y < y0) | (y > y1)
        if not outside.any():
            continue
        i = int(np.argmax(outside))
        px, py, f = x[i], y[i], 1.0
        if i > 0:  # where the segment from the last row inside crosses the window's edge
            dx, dy = x[i] - x[i - 1], y[i] - y[i - 1]
            for edge, start, step in ((x0, x[i - 1], dx), (x1, x[i - 1], dx), (y0, y[i - 1], dy), (y1, y[i - 1], dy)):
                if step != 0.0 and 0.0 <= (edge - start) / step <= f:
                    g = (edge - start) / step
                    cx, cy = x[i - 1] + g * dx, y[i - 1] + g * dy
                    if x0 - 1e-9 * abs(x1 - x0) <= cx <= x1 + 1e-9 * abs(x1 - x0) and \
                            y0 - 1e-9 * abs(y1 - y0) <= cy <= y1 + 1e-9 * abs(y1 - y0):
                        f, px, py = g, cx, cy
        px, py = min(max(px, x0), x1), min(max(py, y0), y1)
        on_x = abs(px - x1) <= 1e-9 * abs(x1 - x0) or abs(px - x0) <= 1e-9 * abs(x1 - x0)
        marker = (">" if px >= x1 else "<") if on_x else ("^" if py >= y1 else "v")
        axis = axes[0]
        sym, unit = names[axis]
        osym, ounit = names[1 - axis]
        v = x if axis == 0 else y
        far = float(v[np.argmax(np.abs(v))])
        where = py if axis == 0 else px
        note = (f"{m}: runs off the panel at {osym} = {_with_unit(where, ounit)} ({sym} reaches "
                f"{_with_unit(far, unit)})")
        ln.set_data(np.r_[x[:i], px], np.r_[y[:i], py])  # the curve ends where it leaves the panel
        for end in a.lines:
            if end.get_gid() == f"end:{m}":
                end.set_visible(False)
        mark, = a.plot([px], [py], marker=marker, ms=9, ls="none", color=ln.get_color(), mec="k", mew=0.6,
                       clip_on=False, zorder=7, label="_runaway")
        a.figure.__dict__.setdefault("_gshlab_runaways", {}).setdefault(m, (mark, note))
        notes.append(note)
    return notes


# ---------------------------------------------------------------------------------------------- legends
LOCATIONS = ("upper left", "upper right", "lower right", "lower left", "center left", "center right",
             "lower center", "upper center", "center")


def _legend(a, handles=None, labels=None, **kw):
    """An axes legend placed where it covers no curve (:func:`place_legends` checks it again once the figure is laid
    out); ``kw`` as ``Axes.legend`` takes them (``loc`` is the first place tried)."""
    kw = {"fontsize": 8, **kw}
    if handles is None:
        handles, labels = a.get_legend_handles_labels()
    elif labels is None:
        labels = [h.get_label() for h in handles]
    a._gshlab_legend = (list(handles), list(labels), kw)
    return a.legend(handles, labels, **kw)


def legend_covers(a, renderer=None) -> list[str]:
    """The labels (or gids) of the curves and markers that the legend of axes ``a`` covers (empty: none)."""
    from matplotlib.transforms import Bbox

    leg = a.get_legend()
    if leg is None or not leg.get_visible():
        return []
    fig = a.figure
    renderer = renderer or fig.canvas.get_renderer()
    box = leg.get_window_extent(renderer)
    inner = Bbox.from_extents(box.x0 + 1, box.y0 + 1, box.x1 - 1, box.y1 - 1)
    axes_box = a.get_window_extent(renderer)
    hit = []
    for ln in a.lines:
        x, y = ln.get_xdata(orig=False), ln.get_ydata(orig=False)
        if len(x) == 0 or not ln.get_visible():
            continue
        xy = ln.get_transform().transform(np.column_stack([np.asarray(x, float), np.asarray(y, float)]))
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if not len(xy):
            continue
        if ln.get_clip_on():  # what lies outside the panel is not drawn
            keep = ((xy[:, 0] >= axes_box.x0 - 1) & (xy[:, 0] <= axes_box.x1 + 1) & (xy[:, 1] >= axes_box.y0 - 1)
                    & (xy[:, 1] <= axes_box.y1 + 1))
        else:
            keep = np.ones(len(xy), bool)
        pts = xy[keep]
        inside = bool(len(pts)) and bool(np.any((pts[:, 0] > inner.x0) & (pts[:, 0] < inner.x1)
                                                & (pts[:, 1] > inner.y0) & (pts[:, 1] < inner.y1)))
        if not inside and ln.get_linestyle() not in ("None", "none", "", " ") and len(xy) > 1:
            from matplotlib.path import Path as MPath

            inside = MPath(xy).intersects_bbox(inner, filled=False)
            if inside and ln.get_clip_on():  # a segment crossing the box only outside the panel does not count
                inside = MPath(xy).intersects_bbox(Bbox.intersection(inner, axes_box) or inner, filled=False)
        if inside:
            hit.append(ln.get_label() if not str(ln.get_label()).startswith("_") else str(ln.get_gid() or "curve"))
    return hit


def _headroom(a, handles, labels, kw, renderer, most: float = 0.55) -> bool:
    """Make room for the legend above the curves: the y axis extended upwards so that the data stay below a legend
    in the upper right or left corner (at most ``most`` of the panel's height given up). False where it cannot."""
    leg = a.legend(handles, labels, loc="upper right", **kw)
    share = leg.get_window_extent(renderer).height / max(a.get_window_extent(renderer).height, 1.0) + 0.04
    if share > most:
        return False
    lo, hi = a.get_ylim()
    if a.get_yscale() == "log":
        if lo <= 0:
            return False
        a.set_ylim(lo, lo * (hi / lo) ** (1.0 / (1.0 - share)))
    elif a.get_yscale() == "linear":
        a.set_ylim(lo, lo + (hi - lo) / (1.0 - share))
    else:
        return False
    for loc in ("upper right", "upper left", "upper center"):
        a.legend(handles, labels, loc=loc, **kw)
        if not legend_covers(a, renderer):
            return True
    a.set_ylim(lo, hi)
    return False


def place_legends(fig, rect=None) -> None:
    """Move every axes legend that covers a curve to a corner or side where it covers none, else outside the panel
    (to its right), and lay the figure out again (``rect``: as ``tight_layout`` takes it)."""
    renderer = fig.canvas.get_renderer()
    moved = False
    for a in fig.axes:
        leg = a.get_legend()
        if leg is None or not legend_covers(a, renderer):
            continue
        stored = getattr(a, "_gshlab_legend", None)
        if stored is not None:
            handles, labels, kw = stored[0], stored[1], dict(stored[2])
        else:
            handles, labels = a.get_legend_handles_labels()
            kw = {"fontsize": leg.get_texts()[0].get_fontsize() if leg.get_texts() else 8}
        kw.pop("loc", None)
        kw.pop("bbox_to_anchor", None)
        if not handles:
            continue
        for loc in LOCATIONS:
            a.legend(handles, labels, loc=loc, **kw)
            if not legend_covers(a, renderer):
                break
        else:
            if not _headroom(a, handles, labels, kw, renderer):
                a.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)
                moved = True
    if moved:
        fig.tight_layout(**({"rect": rect} if rect is not None else {}))


def on_materials(materials: dict) -> str:
    """'gsh, vw on karlsruhe', or 'gsh on ham-river; kolymbas on wu-02' ({model: material}, in the run's order)."""
    if len(set(materials.values())) == 1:
        return f"{', '.join(materials)} on {next(iter(materials.values()))}"
    return "; ".join(f"{m} on {mat}" for m, mat in materials.items())


def _groups(df):
    return list(df.groupby("model", sort=False))


def _limit_lines(a, model, st, curve, g):
    """A model's first limit surface in compression and extension as q against p (``curve``: p, q_tc, q_te and the
    stress ratios at p0, :func:`gshlab.tests_lab.probes.limit_curve`; a straight line where the surface does not move
    with p), each with its label: the compression line where the test reached q > 0, the extension line where it
    reached q < 0."""
    q = g["q"].to_numpy()
    scale = 1e-9 * max(float(np.abs(q).max()), 1.0)
    for key, ratio, ls, where, seen in zip(("q_tc", "q_te"), curve["ratios"], ("--", ":"), ("compression", "extension"),
                                           (q.max() > scale, q.min() < -scale)):
        if seen:
            a.plot(curve["p"], curve[key], ls=ls, lw=0.9,
                   label=f"{model}: limit in {where}, q/p = {ratio:.3g} at p0 (at e0 for every p)", **st)


def axisym_figure(df, title: str = "", limit_lines: dict | None = None, legend: dict | None = None, table=None,
                  stops: dict | None = None, turns: dict | None = None):
    """Axisymmetric tests. Drained: q–ε_a, ε_v–ε_a, q–p (with each model's limit lines), e–log p. Undrained
    (constant volume, ``u_pore``): the effective stress path q–p′ with the limit lines and ○ at the phase
    transformation, q–ε_a, u–ε_a, p′–ε_a. ``legend``: model -> label; ``table``: the comparison table, as a panel;
    ``stops``: model -> the named limit it stopped at (✕ at the end of its curves); ``turns``: model -> (p′, q) of
    its phase transformation as the run located it (else read off the rows). A model that runs away is clipped
    (:func:`clip_runaways`)."""
    from .tests_lab.metrics import phase_transformation

    undrained = "u_pore" in df and float(np.abs(df["eps_v"]).max()) < 1e-9  # at constant volume
    fig, ax = _layout(2, 2, (10, 8), table)
    legend, stops = legend or {}, stops or {}
    path, q_eps = (ax[0, 0], ax[0, 1]) if undrained else (ax[1, 0], ax[0, 0])
    for k, (model, g) in enumerate(_groups(df)):
        st = _style(model, k)
        end = stops.get(model)
        curve(q_eps, 100 * g["eps_a"], g["q"], model, st, end, label=legend.get(model, model))
        curve(path, g["p"], g["q"], model, st, end)
        if undrained:
            curve(ax[1, 0], 100 * g["eps_a"], g["u_pore"], model, st, end)
            curve(ax[1, 1], 100 * g["eps_a"], g["p"], model, st, end)
            if turns is not None:
                pt = turns.get(model)
            else:
                j = phase_transformation({"p": g["p"].to_numpy()})
                pt = None if j is None else (g["p"].iloc[j], g["q"].iloc[j])
            if pt is not None:
                path.plot([pt[0]], [pt[1]], marker="o", ms=7, mfc="white", ls="none", **st)
        else:  # drained paths of one start overlap: each one's end marked
            if not end:
                path.plot([g["p"].iloc[-1]], [g["q"].iloc[-1]], marker="s", ms=5, ls="none", **st)
            curve(ax[0, 1], 100 * g["eps_a"], 100 * g["eps_v"], model, st, end)
            curve(ax[1, 1], g["p"], g["e"], model, st, end)
        if limit_lines and model in limit_lines:
            _limit_lines(path, model, st, limit_lines[model], g)
    q_eps.set(xlabel="axial strain ε_a [%]", ylabel="deviator stress q [kPa]")
    path.set(xlabel=f"mean effective stress p{'′' if undrained else ''} [kPa]", ylabel="deviator stress q [kPa]")
    path.set_xlim(left=0)
    if undrained:
        path.plot([], [], marker="o", ms=7, mfc="white", ls="none", color="0.3",
                  label="phase transformation (p′ stops falling)")
        ax[1, 0].set(xlabel="axial strain ε_a [%]", ylabel="excess pore pressure u [kPa]")
        ax[1, 1].set(xlabel="axial strain ε_a [%]", ylabel="mean effective stress p′ [kPa]")
    else:
        if len(stops) < df["model"].nunique():
            path.plot([], [], marker="s", ms=5, ls="none", color="0.3", label="end of the test")
        ax[0, 1].set(xlabel="axial strain ε_a [%]", ylabel="volumetric strain ε_v [%] (compaction +)")
        ax[1, 1].set(xlabel="mean effective stress p [kPa] (log)", ylabel="void ratio e [-]")
        _log_axis(ax[1, 1])
    stop_key(q_eps, stops)
    for a in [q_eps] + [a for a in ax.flat if a is not q_eps]:  # the notes of the q–ε_a panel first
        clip_runaways(a, "xy" if a is path else "y")
    path.set_xlim(left=0)  # the limit lines start at the origin
    if path.get_legend_handles_labels()[1]:
        _legend(path, fontsize=7)
    return _finish(fig, ax.flat, title, key=q_eps)


BRANCHES = {0: ("loading", "-"), 1: ("unloading", "--"), 2: ("reloading", ":")}


def oedometer_figure(df, title: str = "oedometer", legend: dict | None = None, table=None, stops: dict | None = None):
    """e–log σ_a and K0–log σ_a, the loading, unloading and reloading branches in their own line style; ✕ where a
    model stopped at a named limit (``stops``: model -> limit)."""
    fig, ax = _layout(1, 2, (10, 4.6), table)
    legend, stops = legend or {}, stops or {}
    for k, (model, g) in enumerate(_groups(df)):
        st = _style(model, k)
        seg = g["segment"].clip(lower=0)
        for b, (name, ls) in BRANCHES.items():
            rows = (seg == b).to_numpy()
            if not rows.any():
                continue
            rows = rows | np.r_[rows[1:], False]  # each branch starts where the one before ended
            last = bool(rows[-1])  # the branch the run ended on
            for a, col in ((ax[0], "e"), (ax[1], "K0")):
                curve(a, g["sig_a"][rows], g[col][rows], model, st, stops.get(model) if last else None, ls=ls)
        ax[0].plot([], [], label=legend.get(model, model), **st)
    for b, (name, ls) in BRANCHES.items():
        if ((df["segment"].clip(lower=0)) == b).any():
            ax[1].plot([], [], ls=ls, color="0.3", label=name)
    ax[0].set(xlabel="axial stress σ_a [kPa] (log)", ylabel="void ratio e [-]")
    ax[1].set(xlabel="axial stress σ_a [kPa] (log)", ylabel="K0 = σ_r/σ_a [-]")
    stop_key(ax[0], stops)
    _log_axis(ax[0])
    _log_axis(ax[1])
    for a in ax:
        clip_runaways(a)
    _legend(ax[1], fontsize=9)
    return _finish(fig, ax, title, key=ax[0])


def cyclic_figure(df, metrics=None, title: str = "cyclic", legend: dict | None = None, table=None,
                  stops: dict | None = None):
    """Hysteresis loops q–ε_a, the effective stress path p–q, and p at the end of each cycle; ✕ where a model
    stopped at a named limit (``stops``: model -> limit)."""
    fig, ax = _layout(1, 3, (14, 4.6), table)
    legend, stops = legend or {}, stops or {}
    f, unit = _strain_unit(df["eps_a"])
    for k, (model, g) in enumerate(_groups(df)):
        st = _style(model, k)
        end = stops.get(model)
        curve(ax[0], f * g["eps_a"], g["q"], model, st, end, lw=0.8, label=legend.get(model, model))
        curve(ax[1], g["p"], g["q"], model, st, end, lw=0.8)
        if metrics is not None and len(metrics):
            m = metrics[metrics["model"] == model]
            curve(ax[2], m["cycle"], m["p_end"], model, st, end, marker="o", ms=3)
    ax[0].set(xlabel=f"axial strain ε_a {unit}", ylabel="deviator stress q [kPa]")
    ax[1].set(xlabel="mean effective stress p [kPa]", ylabel="deviator stress q [kPa]")
    ax[2].set(xlabel="cycle [-]", ylabel="mean effective stress at cycle end [kPa]")
    from matplotlib.ticker import MaxNLocator

    ax[0].xaxis.set_major_locator(MaxNLocator(6))
    ax[2].xaxis.set_major_locator(MaxNLocator(integer=True))
    stop_key(ax[0], stops)
    for a in ax:
        clip_runaways(a, "xy" if a is ax[1] else "y")
    return _finish(fig, ax, title, key=ax[0])


# ---------------------------------------------------------------------------------------------- paths with shear
SHEAR = {5: ("12", 0), 4: ("13", 0), 3: ("23", 1)}  # Mandel index -> (component, index of the normal stress σ_ii)


def shear_frame(run):
    """A run whose path shears (a shear strain or stress beyond round-off): per model and row the shear component
    with the largest strain, τ = σ_ij, γ = 2ε_ij, the normal stress σ_ii of the plane it acts on, ε_v, e (and u_pore);
    None for a coaxial path. ``attrs["component"]``: "12", "13" or "23"."""
    import pandas as pd

    from .tensor import SQRT2

    results = list(getattr(run, "results", ()))
    if not results:
        return None
    amount = {k: max(float(np.abs(r.strain[:, k]).max()) for r in results) for k in SHEAR}
    k = max(amount, key=amount.get)
    if amount[k] <= 1e-12:
        return None
    comp, normal = SHEAR[k]
    frames = []
    for r in results:
        f = r.frame()
        cols = {"model": r.model.label, "tau": r.stress[:, k] / SQRT2, "gamma": SQRT2 * r.strain[:, k],
                "sig_n": r.stress[:, normal], "eps_v": f["eps_v"].to_numpy(), "e": f["e"].to_numpy()}
        if "u_pore" in f:
            cols["u_pore"] = f["u_pore"].to_numpy()
        frames.append(pd.DataFrame(cols))
    out = pd.concat(frames, ignore_index=True)
    out.attrs["component"] = comp
    return out


def _held(a, values, axis: str = "y") -> None:
    """An axis whose quantity was held: ±5 % around the value (not its round-off), no offset notation."""
    (a.yaxis if axis == "y" else a.xaxis).get_major_formatter().set_useOffset(False)
    held = _held_range(values)
    if held:
        (a.set_ylim if axis == "y" else a.set_xlim)(*held)


def shear_figure(df, title: str = "", legend: dict | None = None, stops: dict | None = None):
    """A path with shear (``shear_frame``): τ–γ, the stress path τ–σ_n, σ_n–γ, and ε_v–γ (or u–γ); ✕ where a model
    stopped at a named limit (``stops``: model -> limit)."""
    fig, ax = _layout(2, 2, (10, 8))
    legend, stops = legend or {}, stops or {}
    ij = df.attrs.get("component", "12")
    n = f"σ_{ij[0] * 2}"
    for k, (model, g) in enumerate(_groups(df)):
        st = _style(model, k)
        end = stops.get(model)
        curve(ax[0, 0], 100 * g["gamma"], g["tau"], model, st, end, label=legend.get(model, model))
        curve(ax[0, 1], g["sig_n"], g["tau"], model, st, end)
        curve(ax[1, 0], 100 * g["gamma"], g["sig_n"], model, st, end)
        curve(ax[1, 1], 100 * g["gamma"], g["u_pore"] if "u_pore" in g else 100 * g["eps_v"], model, st, end)
    gam, tau = f"shear strain γ = 2ε_{ij} [%]", f"shear stress τ = σ_{ij} [kPa]"
    ax[0, 0].set(xlabel=gam, ylabel=tau)
    ax[0, 1].set(xlabel=f"normal stress σ_n = {n} [kPa]", ylabel=tau)
    ax[1, 0].set(xlabel=gam, ylabel=f"normal stress σ_n = {n} [kPa]")
    ax[1, 1].set(xlabel=gam, ylabel="excess pore pressure u [kPa]" if "u_pore" in df else
                 "volumetric strain ε_v [%] (compaction +)")
    stop_key(ax[0, 0], stops)
    for a in ax.flat:
        clip_runaways(a, "xy" if a is ax[0, 1] else "y")
    _held(ax[0, 1], df["sig_n"], "x")
    _held(ax[1, 0], df["sig_n"], "y")
    return _finish(fig, ax.flat, title, key=ax[0, 0])


def _pi_xy(d1, d2, d3):
    """Deviatoric-plane coordinates with the axis-1 direction pointing up."""
    return (np.asarray(d2) - np.asarray(d3)) / np.sqrt(2.0), (2 * np.asarray(d1) - d2 - d3) / np.sqrt(6.0)


#: line style of each limit surface in the yield figure
SURFACE_LINE = {"stability": ":", "flow": "-", "bound": "-"}


def _ticker():
    import matplotlib.ticker as ticker

    return ticker


def _deviatoric_loop(g):
    """The closed loop of a limit surface in the deviatoric plane (all six sectors) from its rows over 0…60°."""
    th = np.radians(g["lode_deg"].to_numpy())
    r = g["ratio_s"].to_numpy()
    unit = np.sqrt(2.0 / 3.0) * np.array([np.cos(th), np.cos(th - 2 * np.pi / 3), np.cos(th + 2 * np.pi / 3)])
    dev = r * unit  # σ_s/p times the unit deviator, per Lode angle
    pts = np.vstack([np.c_[_pi_xy(dev[a], dev[b], dev[c])] for a, b, c in
                     ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))])
    loop = pts[np.argsort(np.arctan2(pts[:, 1], pts[:, 0]))]
    return np.vstack([loop, loop[:1]]), dev


def yield_figure(df, flows: dict | None = None, title: str = "", first: dict | None = None):
    """Limit surfaces in the deviatoric plane (σ_s/p, all six sectors; one loop per model, surface and p) with flow
    directions on them; beside it the Mohr–Coulomb angle, the flow angle to the normal and the dilatancy — against
    p in triaxial compression (solid) and extension (dashed) when there are several p, else against the Lode
    angle. ``flows``: {(model, surface, p): [(lode_deg, unit flow direction)]}; ``first``: {(model, surface, p):
    Lode angles where that surface is the first the stress reaches} — a surface drawn thin where another comes
    first."""
    plt = _plt()
    fig = plt.figure(figsize=(14, 9))
    ax0 = fig.add_subplot(1, 2, 1)
    axs = [fig.add_subplot(3, 2, k) for k in (2, 4, 6)]
    ps = sorted(df["p"].unique())
    against_p = len(ps) > 1
    first = first or {}
    models = list(dict.fromkeys(df["model"]))
    for k, model in enumerate(models):
        st = _style(model, k)
        for surface, gs in df[df["model"] == model].groupby("surface", sort=False):
            ls = SURFACE_LINE.get(surface, "-")
            label = f"{model} {surface}"
            at = sorted(gs["p"].unique())
            for j, (p, g) in enumerate(gs.groupby("p")):
                if surface != "flow" and p not in (at[0], at[-1]):
                    continue  # the surfaces that hardly move with p: their loops at the lowest and highest p
                loop, dev = _deviatoric_loop(g)
                fade = 1.0 - 0.6 * ps.index(p) / max(len(ps) - 1, 1)
                ax0.plot(loop[:, 0], loop[:, 1], ls=ls, lw=1.6 * fade + 0.4, alpha=0.35 + 0.65 * fade,
                         label=label if not j else None, **st)
                if surface == "flow" and against_p:  # p on the left, where no arrows are drawn
                    mid = len(g) // 2
                    x, y = _pi_xy(dev[0][mid], dev[1][mid], dev[2][mid])
                    ax0.text(-abs(x) + 0.02, y, f"{p:g}", fontsize=7, color=st["color"], va="center")
                for th, d in (flows or {}).get((model, surface, p), [])[::3] if not j else ():
                    i = int(np.flatnonzero(g["lode_deg"].to_numpy() == th)[0])
                    x0, y0 = _pi_xy(dev[0][i], dev[1][i], dev[2][i])
                    dx, dy = _pi_xy(d[0] - d[:3].mean(), d[1] - d[:3].mean(), d[2] - d[:3].mean())
                    nrm = np.hypot(dx, dy)
                    if nrm > 0:
                        ax0.annotate("", xy=(x0 + 0.2 * dx / nrm, y0 + 0.2 * dy / nrm), xytext=(x0, y0),
                                     arrowprops=dict(arrowstyle="->", color=st["color"], lw=1.0))
            if against_p:
                for th, tag, marker in ((0.0, "compression", "o"), (60.0, "extension", "s")):
                    g = gs[gs["lode_deg"] == th].sort_values("p")
                    if not len(g):
                        continue
                    x = g["p"].to_numpy()
                    on = np.array([th in first.get((model, surface, p), (th,)) for p in x])
                    for a, col in zip(axs, ("phi_mc_deg", "flow_angle_deg", "dilatancy")):
                        y = g[col].to_numpy()
                        a.plot(x, y, ls="-" if th == 0.0 else "--", lw=0.8, alpha=0.5, **st)
                        a.plot(x[on], y[on], ls="none", marker=marker, ms=5,
                               label=f"{label}, {tag}" if col == "phi_mc_deg" else None, **st)
                        a.plot(x[~on], y[~on], ls="none", marker=marker, ms=5, mfc="none", **st)
                    if th == 0.0:
                        axs[0].annotate(label, (x[-1], g["phi_mc_deg"].iloc[-1]), xytext=(4, 0),
                                        textcoords="offset points", fontsize=7, color=st["color"], va="center")
            else:
                g = gs.sort_values("lode_deg")
                if not first.get((model, surface, ps[0]), (0.0,)):
                    label += " (another surface comes first)"
                for a, col in zip(axs, ("phi_mc_deg", "flow_angle_deg", "dilatancy")):
                    a.plot(g["lode_deg"], g[col], ls=ls, label=label if col == "phi_mc_deg" else None, **st)
    for ang_deg, name in ((90, "σ_1 (axial)"), (210, "σ_2"), (330, "σ_3")):
        a = np.radians(ang_deg)
        ax0.plot([0, 1.6 * np.cos(a)], [0, 1.6 * np.sin(a)], color="0.6", lw=0.7, ls=":")
        ax0.text(1.65 * np.cos(a), 1.65 * np.sin(a), name, ha="center", va="center", fontsize=9, color="0.4")
    ax0.set_aspect("equal")
    where = f"p = {', '.join(f'{p:g}' for p in ps)} kPa" + ("\n(GSH's flow loops labelled with p)" if against_p else "")
    ax0.set(xlabel="deviatoric plane, (σ_2 − σ_3)/(√2 p) [-]", ylabel="(2σ_1 − σ_2 − σ_3)/(√6 p) [-]",
            title=f"limit surfaces (σ_s/p) and flow directions on them\n{where}")
    ax0.legend(loc="upper left", fontsize=8)
    if against_p:
        axs[0].set(ylabel="Mohr–Coulomb angle φ [°]",
                   title="against p: ● compression, ■ extension\nopen: another surface comes first")
        axs[1].set(ylabel="flow angle to normal [°]")
        axs[2].set(xlabel="mean stress p [kPa]", ylabel="dilatancy −dε_v/dε_q [-]")
        for a in axs:
            if ps[-1] > 4.0 * ps[0]:
                a.set_xscale("log")
                a.xaxis.set_minor_locator(_ticker().NullLocator())
            a.set_xticks(ps, [f"{p:g}" for p in ps])
            a.set_xlim(ps[0] / 1.15 if ps[-1] > 4.0 * ps[0] else None, ps[-1] * 1.6)
    else:
        axs[0].set(ylabel="Mohr–Coulomb angle φ [°]")
        axs[1].set(ylabel="flow angle to normal [°]")
        axs[2].set(xlabel="Lode angle θ [°] (0 = compression, 60 = extension)", ylabel="dilatancy −dε_v/dε_q [-]")
        axs[0].legend(fontsize=8)
    return _finish(fig, [ax0, *axs], title)


#: at most this many states get an envelope panel in the rates figure (the table has every state)
RATES_PANELS = 10


def rates_figure(df, envelopes: dict, states: list, operators: dict, title: str = ""):
    """The rate forms side by side: per state (at most :data:`RATES_PANELS`) each model's response envelope σ̇(α)
    in the Rendulic plane (σ̇_a, √2 σ̇_r) divided by its own stiffness |H| (or |L|), its |D| term Λ/|H| marked ×;
    then the angles ∠(H, L), ∠(Λ, N) and the norms |H⁻¹Λ|_ε, |L⁻¹N| over the states.
    ``envelopes``: {(state, model): (N, 6) stress rates / stiffness}; ``operators``: the metadata's
    {model: [{state, H, Lambda, metric}]}."""
    plt = _plt()
    shown = states[:RATES_PANELS]
    panels = len(shown) + 2
    # four or three columns, whichever leaves fewer slots empty (the default 7 states: 3 x 3, none)
    ncols = panels if panels <= 4 else min((4, 3), key=lambda c: (-panels % c, -c))
    nrows = -(-panels // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 3.5 * nrows), squeeze=False)
    axes = axes.ravel()
    models = list(dict.fromkeys([*df["model"], *df["partner"]]))
    style = {m: _style(m, k) for k, m in enumerate(models)}
    for a, st in zip(axes, shown):
        k = st["state"]
        for m in models:
            r = envelopes[(k, m)]
            x, y = r[:, 0], np.sqrt(2.0) * 0.5 * (r[:, 1] + r[:, 2])
            a.plot(np.r_[x, x[:1]], np.r_[y, y[:1]], label=m, **style[m])
            op = next(o for o in operators[m] if o["state"] == k)
            lam = np.asarray(op["Lambda"]) / np.linalg.norm(op["H"])
            a.plot([lam[0]], [np.sqrt(2.0) * 0.5 * (lam[1] + lam[2])], marker="x", ms=7, ls="none", **style[m])
        a.plot([0], [0], marker="+", color="0.3", ms=8)
        a.set_aspect("equal", adjustable="datalim")
        lines = [f"σ_a = {st['sig_a']:g}, σ_r = {st['sig_r']:g} kPa, e = {st['e']:g}"]
        for r in df[df["state"] == k].itertuples():
            lines.append(f"{r.partner}: ∠(H,L) {r.angle_H_L_deg:.1f}°, ∠(Λ,N) {r.angle_Lambda_N_deg:.1f}°, "
                         f"|H|/|L| {r.ratio_H_L:.3g}")
        a.set_title("\n".join(lines), fontsize=8)
        a.set_xlabel("σ̇_a/|H| [-]", fontsize=8)
        a.set_ylabel("√2 σ̇_r/|H| [-]", fontsize=8)
        a.tick_params(labelsize=7)
    axes[0].plot([], [], marker="x", ls="none", color="0.3", label="the |D| term, Λ/|H| or N/|L|")
    axes[0].legend()  # the key above the panels (_finish)
    ang, nrm = axes[len(shown)], axes[len(shown) + 1]
    labels = [f"{st['sig_a']:g},{st['sig_r']:g}" + (f"\ne {st['e']:g}" if len({s['e'] for s in states}) > 1 else "")
              for st in states]
    for j, (partner, g) in enumerate(df.groupby("partner", sort=False)):
        pst = style[partner]
        x = g["state"].to_numpy()
        ang.plot(x, g["angle_H_L_deg"], marker="o", ls="-", label=f"∠(H, L), {partner}", **pst)
        ang.plot(x, g["angle_Lambda_N_deg"], marker="s", ls="--", label=f"∠(Λ, N), {partner}", **pst)
        nrm.plot(x, g["norm_Linv_N"], marker="s", ls="--", label=f"|L⁻¹N|, {partner}", **pst)
        if not j:
            for model, gg in g.groupby("model", sort=False):
                nrm.plot(gg["state"], gg["norm_Hinv_Lambda"], marker="o", ls="-", label=f"|H⁻¹Λ|_ε, {model}",
                         **style[model])
    nrm.axhline(1.0, color="0.5", lw=0.8, ls=":")
    for a, ylabel in ((ang, "angle between the operators [°]"), (nrm, "|H⁻¹Λ|_ε, |L⁻¹N| [-] (1: on the surface)")):
        a.set_xticks(range(len(states)), labels, fontsize=6.5, rotation=0)
        a.set_xlabel("state σ_a,σ_r [kPa]", fontsize=8)
        a.set_ylabel(ylabel, fontsize=8)
        a.tick_params(axis="y", labelsize=7)
        a.legend(fontsize=6.5)
    for a in axes[panels:]:
        a.set_axis_off()
    return _finish(fig, list(axes[:panels]), title, key=axes[0])


def moduli_figure(df, title: str = "small-strain moduli"):
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for k, (model, g) in enumerate(_groups(df)):
        st = _style(model, k)
        x = g["p"]
        ax[0].plot(x, g["E_v"] / 1e3, marker="o", ms=3, label=f"{model} E_v", **st)
        ax[0].plot(x, g["E_h"] / 1e3, marker="s", ms=3, ls="--", label=f"{model} E_h", **st)
        ax[1].plot(x, g["G_vh"] / 1e3, marker="o", ms=3, label=f"{model} G_vh", **st)
        ax[1].plot(x, g["G_hh"] / 1e3, marker="s", ms=3, ls="--", label=f"{model} G_hh", **st)
        if "KJ_E_v" in g:  # Kuwano & Jardine's empirical fits, dotted, as in the seed's Figs 6-8
            for a, (k1, k2) in zip(ax[:2], (("KJ_E_v", "KJ_E_h"), ("KJ_G_vh", "KJ_G_hh"))):
                a.plot(x, g[k1] / 1e3, ls=":", color="0.3", label=f"KJ fit {k1[3:]}")
                a.plot(x, g[k2] / 1e3, ls="-.", color="0.3", label=f"KJ fit {k2[3:]}")
        ax[2].plot(x, g["nu_vh"], marker="o", ms=3, label=f"{model} ν_vh", **st)
        ax[2].plot(x, g["nu_hh"], marker="s", ms=3, ls="--", label=f"{model} ν_hh", **st)
    ax[0].set(xlabel="mean stress p [kPa]", ylabel="Young's moduli [MPa]")
    ax[1].set(xlabel="mean stress p [kPa]", ylabel="shear moduli [MPa]")
    ax[2].set(xlabel="mean stress p [kPa]", ylabel="Poisson's ratios [-]")
    for a in ax:
        a.legend(fontsize=8)
    return _finish(fig, ax, title)


# ---------------------------------------------------------------------------------------------- direct simple shear
def _friction_deg(g) -> np.ndarray:
    """atan(τ/σ_v) in degrees, row by row."""
    return np.degrees(np.arctan2(g["tau"].to_numpy(), g["sig_v"].to_numpy()))


def _symlog_gamma(ax, gamma, amplitude: float, f: float) -> str:
    """A sample that ran away (liquefaction) strains far beyond its loops: linear within twice the first cycle's
    amplitude, logarithmic beyond, so that both show. Returns what to add to the axis label."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator

    big = float(np.abs(gamma).max())
    if not (amplitude > 0.0 and big > 20.0 * amplitude):
        ax.xaxis.set_major_locator(MaxNLocator(7, steps=[1, 2, 2.5, 5, 10]))
        return ""
    lin = float(f"{2.0 * amplitude * f:.1g}")
    ax.set_xscale("symlog", linthresh=lin, linscale=1.5)
    decades = [10.0 ** k for k in range(int(np.floor(np.log10(lin))) + 1, int(np.ceil(np.log10(big * f))) + 1)
               if 10.0 ** k >= 3.0 * lin]
    ax.xaxis.set_major_locator(FixedLocator(sorted({0.0, lin, -lin, *decades, *(-d for d in decades)})))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    return f", linear within ±{lin:g}, logarithmic beyond"


def dss_figure(df, cycles=None, title: str = "", legend: dict | None = None, control: str = "monotonic",
               criteria: tuple[float, float] = (0.0, 0.0), table=None, stops: dict | None = None):
    """Direct simple shear, four panels. All: τ–γ and the stress path τ–σ_v (dashed: the largest mobilised friction
    atan(|τ|/σ_v) of each model). Monotonic: ε_v–γ (drained) or u_pore–γ (undrained) and atan(τ/σ_v)–γ. Cyclic
    (``cycles``: the per-cycle table): per cycle N the largest r_u (undrained; drained: ε_v at its end), and under
    stress control the double amplitude γ_DA, or under strain control (γ_DA prescribed) the secant modulus of whole
    loops; ``criteria``: the liquefaction criteria (γ_DA, r_u) drawn dashed, ★ at the first cycle meeting one.
    ``legend``: model -> its label (material, e0, where it stopped); ``table``: the comparison table, as a panel;
    ``stops``: model -> the named limit it stopped at (✕ at the end of its curves; a curve of a few rows has a
    marker at each)."""
    from matplotlib.ticker import MaxNLocator

    fig, ax = _layout(2, 2, (11, 8.4), table)
    a = list(ax.flat)
    legend, stops = legend or {}, stops or {}
    cyclic = control != "monotonic"
    undrained = "u_pore" in df
    gamma_da, r_u = criteria
    f, unit = _strain_unit(df["gamma"]) if cyclic else (100.0, "[%]")
    sig_v_max = 1.1 * float(df["sig_v"].max())
    for k, (model, g) in enumerate(_groups(df)):
        st = _style(model, k)
        end = stops.get(model)
        curve(a[0], f * g["gamma"], g["tau"], model, st, end, label=legend.get(model, model))
        curve(a[1], g["sig_v"], g["tau"], model, st, end)
        phi = float(np.abs(_friction_deg(g)).max())
        slope = np.tan(np.radians(phi))
        for side in ((1.0, -1.0) if cyclic else (1.0,)):
            a[1].plot([0.0, sig_v_max], [0.0, side * slope * sig_v_max], ls="--", lw=0.8,
                      label=f"{model}: largest atan(|τ|/σ_v) = {phi:.1f}°" if side > 0 else None, **st)
        if not cyclic:
            curve(a[2], f * g["gamma"], g["u_pore"] if undrained else 100.0 * g["eps_v"], model, st, end)
            curve(a[3], f * g["gamma"], _friction_deg(g), model, st, end)
            continue
        m = cycles[cycles["model"] == model]
        a[2].plot(m["cycle"], m["r_u_max"] if undrained else 100.0 * m["eps_v_end"], marker="o", ms=3, **st)
        if control == "strain":
            m = m[m["complete"]]
        y = 100.0 * m["gamma_da"] if control == "stress" else m["G_sec"] / 1e3
        a[3].plot(m["cycle"], y, marker="o", ms=3, **st)
        met = (m["liquefied_gamma"] | m["liquefied_ru"]) if "liquefied_ru" in m else m["liquefied_gamma"]
        if met.any():
            first = int(np.argmax(met.to_numpy()))
            a[3].plot([m["cycle"].iloc[first]], [y.iloc[first]], marker="*", ms=13, ls="none", **st)
    first_amplitude = 0.5 * float(cycles.loc[cycles["cycle"] == 1, "gamma_da"].max()) if cyclic and len(cycles) else 0
    a[0].set(xlabel=f"shear strain γ = 2ε_12 {unit}" + _symlog_gamma(a[0], df["gamma"], first_amplitude, f),
             ylabel="shear stress τ = σ_12 [kPa]")
    a[1].set(xlabel="vertical effective stress σ_v [kPa]", ylabel="shear stress τ = σ_12 [kPa]", xlim=(0, sig_v_max))
    stop_key(a[0], stops)
    if not cyclic:
        a[2].set(xlabel=f"shear strain γ {unit}", ylabel="excess pore pressure u = σ_v0 − σ_v [kPa]" if undrained
                 else "volumetric strain ε_v [%] (compaction +)")
        a[3].set(xlabel=f"shear strain γ {unit}", ylabel="mobilised friction atan(τ/σ_v) [°]")
    else:
        if undrained:
            a[2].axhline(r_u, ls="--", lw=0.9, color="0.4", label=f"r_u = {r_u:g}")
            _legend(a[2], loc="lower right", fontsize=8)
        a[2].set(xlabel="cycle N [-]", ylabel="largest pore-pressure ratio r_u = u/σ_v0 in the cycle [-]" if undrained
                 else "volumetric strain ε_v at the cycle's end [%] (compaction +)")
        star = "★ N_liq: the first cycle meeting a criterion"
        if control == "stress":
            a[3].axhline(100.0 * gamma_da, ls="--", lw=0.9, color="0.4", label=f"γ_DA = {100 * gamma_da:g} %  ({star})")
            a[3].set(ylabel="double amplitude γ_DA = γ_max − γ_min [%]")
            _log_axis(a[3], "y", wide=float(cycles["gamma_da"].max()) > 30.0 * float(cycles["gamma_da"].min()))
        else:
            a[3].plot([], [], marker="*", ms=10, ls="none", color="0.4", label=star)
            a[3].set(ylabel="secant shear modulus G_sec = Δτ/Δγ of whole loops [MPa]", ylim=(0, None))
        a[3].set(xlabel="cycle N [-]")
        _legend(a[3], fontsize=8)
        for x in a[2:]:
            x.xaxis.set_major_locator(MaxNLocator(integer=True))
    for x in a:
        clip_runaways(x, "xy" if x is a[1] else "y")
    a[1].set_xlim(0, sig_v_max)
    _legend(a[1], fontsize=7)
    return _finish(fig, a, title, key=a[0])


def csr_n_axes(ax, points: list[dict]) -> None:
    """The CSR–N curve: cycles to liquefaction (log) against the cyclic stress ratio, one line per group.

    ``points``: dicts with ``group`` (the legend label), ``model`` (its style), ``csr``, ``liquefied``, ``N_liq``,
    ``cycles_done`` and ``note``. A point that did not liquefy is drawn open at the cycles it ran, with an arrow to
    the right and its note ("not liquefied in 20 cycles", or the limit it stopped at): never dropped."""
    groups = list(dict.fromkeys(p["group"] for p in points))
    seen: dict = {}  # groups of one model share its colour and differ in line and marker
    notes: dict = {}  # csr -> the notes of the open points there (stacked, so that none covers another)
    for k, name in enumerate(groups):
        pts = sorted((p for p in points if p["group"] == name), key=lambda p: p["csr"])
        model = pts[0]["model"]
        st = _style(model, k)
        j = seen[model] = seen.get(model, -1) + 1
        liq = [p for p in pts if p["liquefied"]]
        ax.plot([p["N_liq"] for p in liq], [p["csr"] for p in liq], marker="osD^"[j % 4], ms=5,
                ls=("-", "--", ":", "-.")[j % 4], label=name, **st)
        for p in pts:
            if p["liquefied"]:
                continue
            n = max(p["cycles_done"], 1)
            ax.plot([n], [p["csr"]], marker="osD^"[j % 4], ms=6, mfc="white", ls="none", **st)
            ax.annotate("", xy=(1.6 * n, p["csr"]), xytext=(n, p["csr"]),
                        arrowprops=dict(arrowstyle="->", color=st["color"], lw=1.0))
            notes.setdefault(round(p["csr"], 9), []).append((n, p["note"], st["color"]))
    for csr, here in notes.items():  # one line per note at a CSR, around it, from the rightmost arrow on
        right = max(n for n, _, _ in here)
        for k, (n, note, colour) in enumerate(here):
            ax.annotate(note, xy=(1.7 * right, csr), xytext=(0, 8.5 * (k - (len(here) - 1) / 2)),
                        textcoords="offset points", fontsize=7, va="center", color=colour)
    ax.set_xscale("log")
    ax.set(xlabel="cycles to liquefaction N_liq (log)", ylabel="cyclic stress ratio CSR = τ_a/σ_v0 [-]")
    n_max = max([p["N_liq"] if p["liquefied"] else p["cycles_done"] for p in points] + [1])
    open_points = not all(p["liquefied"] for p in points)
    ax.set_xlim(0.7, n_max * (12.0 if open_points else 1.5))  # room for the notes of the open points
    ax.set_ylim(0.0, 1.12 * max([p["csr"] for p in points] + [0.0]) or 1.0)
    ax.plot([], [], marker="o", mfc="white", ls="none", color="0.3", label="○→ not liquefied (cycles run)")
    _legend(ax, fontsize=8)
