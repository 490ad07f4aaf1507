"""Figures fit for a report: titles naming the test, the material, e0 and the start; a legend entry for every kind
of line; a layout per test; readable log axes; keyed sweep colours."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

import gshlab  # noqa: E402
from gshlab.cli.lab import figure  # noqa: E402
from gshlab.plot import _log_axis  # noqa: E402
from gshlab.tests_lab.catalog import COMPARE, TESTS  # noqa: E402
from gshlab.tests_lab.options import run_outputs  # noqa: E402


def _figure(test, **options):
    run = test.lab_run(options)
    df, tables, _ = run_outputs(test, run)
    return figure(test, run, df, tables, {})


def _title(fig) -> str:
    return fig._suptitle.get_text()


def _labels(ax) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def _all_labels(fig) -> list[str]:
    """Every legend text of the figure: its panels' legends and the legend above the panels."""
    return [t for a in fig.axes for t in _labels(a)] + [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def _ylabels(fig) -> list[str]:
    return [a.get_ylabel() for a in fig.axes]


def test_drained_triaxial_title_names_material_e0_p0_and_the_limit_lines_are_in_the_legend():
    fig = _figure(TESTS["triaxial"], model="gsh,vw", material="karlsruhe", p0=150.0, e0=0.68, axial_strain=0.02,
                  points=20)
    title = _title(fig)
    assert "drained triaxial compression" in title and "karlsruhe" in title and "e0 = 0.68" in title
    assert "p0 = 150 kPa" in title
    qp = next(a for a in fig.axes if a.get_xlabel().startswith("mean effective stress p [kPa]")
              and a.get_yscale() == "linear")
    labels = _labels(qp)
    assert any(t.startswith("vw: limit in compression, q/p = ") for t in labels)
    assert any(t.startswith("gsh: limit in compression, q/p = ") for t in labels)
    assert not any("extension" in t for t in labels)  # a compression test: no extension line taking half the panel
    plt.close(fig)


def test_undrained_triaxial_has_its_own_layout():
    fig = _figure(TESTS["triaxial"], model="vw", drained=False, p0=200.0, axial_strain=0.03, points=40)
    ylabels = _ylabels(fig)
    assert any("excess pore pressure u" in y for y in ylabels)
    assert any("mean effective stress p′" in y for y in ylabels)
    assert not any("volumetric strain" in y or "void ratio" in y for y in ylabels)
    path = next(a for a in fig.axes if "p′" in a.get_xlabel())
    assert any("phase transformation" in t for t in _labels(path))
    plt.close(fig)


def test_oedometer_marks_loading_unloading_and_reloading():
    fig = _figure(TESTS["oedometer"], model="vw", sigma_max=800.0, unload_to=200.0, reload_to=600.0, points=10)
    assert {"loading", "unloading", "reloading", "vw"} <= set(_all_labels(fig))
    assert "σ_a 100 → 800 → 200 → 600 kPa" in _title(fig) and "K0 = 0.5" in _title(fig)
    plt.close(fig)


def test_cyclic_and_compare_figures_are_titled_and_the_comparison_has_its_table():
    fig = _figure(COMPARE["cyclic"], model="vw,vw+igs", cycles=2)
    assert "undrained cyclic triaxial" in _title(fig) and "karlsruhe" in _title(fig) and "p0 = 100 kPa" in _title(fig)
    table = [a for a in fig.axes if a.get_label() == "comparison table"]
    assert len(table) == 1 and table[0].tables
    cells = {c.get_text().get_text() for c in table[0].tables[0].get_celld().values()}
    assert {"p_end", "dp_per_cycle", "G0", "vw+igs − vw"} <= cells
    plt.close(fig)


def test_a_run_file_with_shear_is_drawn_as_shear():
    doc = {"model": ["vw"], "name": "shear test", "start": {"p0": 100.0},
           "segment": [{"eps_12": {"by": 0.005}, "sig_a": "hold", "eps_r": "hold", "points": 10}]}
    from gshlab.tests_lab.runfile import run_file

    run = run_file(doc)
    df, tables, _ = run_outputs(TESTS["run"], run)
    fig = figure(TESTS["run"], run, df, tables, {})
    xlabels = [a.get_xlabel() for a in fig.axes]
    assert "shear strain γ = 2ε_12 [%]" in xlabels and "normal stress σ_n = σ_11 [kPa]" in xlabels
    assert "shear test" in _title(fig)
    plt.close(fig)


@pytest.mark.parametrize("lo,hi", [(100.0, 230.0), (150.0, 180.0), (100.0, 1000.0), (0.5, 3e4), (150.0, 150.0)])
def test_log_axes_carry_at_least_three_tick_labels(lo, hi):
    fig, ax = plt.subplots()
    ax.plot([lo, hi], [0, 1])
    _log_axis(ax)
    fig.canvas.draw()
    x0, x1 = ax.get_xlim()
    inside = [t for t in ax.get_xticks() if x0 <= t <= x1]
    labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    assert len(inside) >= 3 and len(labels) >= 3, (inside, labels)
    plt.close(fig)


def test_sweep_overviews_key_their_colours_by_the_swept_values():
    from gshlab.studies.figures import sweep_figure

    res = gshlab.sweep("triaxial", grid={"p0": [50.0, 100.0]}, model="vw", axial_strain=0.01, points=5)
    fig = sweep_figure("triaxial", res.frame, res.summary, res.axes, res.metadata)
    assert {"p0 = 50 kPa", "p0 = 100 kPa"} <= set(_labels(fig.axes[0]))
    assert "vw (karlsruhe, e0 = 0.7, p0 = 50 … 100 kPa)" in _title(fig)
    plt.close(fig)
    res = gshlab.sweep("cyclic", random={"amplitude": (1e-5, 1e-4, "log")}, samples=13, model="vw", cycles=1)
    fig = sweep_figure("cyclic", res.frame, res.summary, res.axes, res.metadata)
    bars = [a for a in fig.axes if a.get_ylabel() == "amplitude" or a.get_label() == "<colorbar>"]
    assert bars, [a.get_label() for a in fig.axes]  # 13 points: a colour bar over the amplitude
    assert not any(t.startswith("point") for t in _labels(fig.axes[0]))
    plt.close(fig)


def test_probe_figures_name_the_material_and_void_ratio():
    fig = _figure(TESTS["moduli"], model="gsh", material="ham-river")
    assert "ham-river" in _title(fig) and "e = 0.66" in _title(fig)
    plt.close(fig)
    fig = _figure(TESTS["yield"], model="vw", lode_angles=3, e0=0.75)
    assert "karlsruhe" in _title(fig) and "e = 0.75" in _title(fig)
    plt.close(fig)
