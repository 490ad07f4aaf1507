"""``gshlab report``: the quick campaign written as one page — its figures, tables, commands and words; every number
it quotes in report.json, and a sample of them equal to the single commands that make them; the page rendered from
report.json alone; bad input refused before anything runs; an earlier report replaced, a failed one never; and the
page opened in a real (headless) browser, where one is installed.

The quick report runs once per module (~25 s of CPU on this project's machine)."""
import json
import re
import shlex
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest

from gshlab.errors import InputError
from gshlab.studies.report import ReportError, render_html, run_report

MATERIAL = "karlsruhe"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "karlsruhe"
    report = run_report(out, MATERIAL, quick=True)
    return out, report


def _gshlab(args: list, cwd: Path) -> None:
    """A single gshlab command, through the command line's own entry point, run in the folder ``cwd``."""
    import os

    from gshlab.cli import main

    here = os.getcwd()
    os.chdir(cwd)
    try:
        main(list(args))
    except SystemExit as e:
        assert e.code == 0, f"gshlab {' '.join(args)} exited {e.code}"
    finally:
        os.chdir(here)


class _Text(HTMLParser):
    """The page's own text: outside code, pre, attributes, labels (Figure 3., Table 2.) and text quoted from gshlab's
    other outputs (class quote: a parameter's meaning and source, a run's notes and warnings)."""

    def __init__(self):
        super().__init__()
        self.skip, self.stack, self.parts = 0, [], []
        self.images, self.tables, self.pres, self.figures = [], 0, [], 0
        self._pre = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        skip = tag in ("code", "pre", "style", "script", "title") or bool(
            {"sources", "quote", "label"} & set((a.get("class") or "").split()))
        self.stack.append(skip)
        self.skip += skip
        if tag == "img":
            self.images.append(a.get("src", ""))
        self.tables += tag == "table"
        self.figures += tag == "figure"
        if tag == "pre":
            self._pre = []

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        self.handle_endtag(tag)

    def handle_endtag(self, tag):
        if tag == "pre" and self._pre is not None:
            self.pres.append("".join(self._pre))
            self._pre = None
        if self.stack:
            self.skip -= self.stack.pop()

    def handle_data(self, data):
        if self._pre is not None:
            self._pre.append(data)
        if not self.skip:
            self.parts.append(data)


def _page(out: Path) -> _Text:
    p = _Text()
    p.feed((out / "index.html").read_text(encoding="utf-8"))
    return p


#: a number on the page: not part of a word (e0, E50, §H2) or of a longer number
NUMBER = re.compile(r"(?<![\w.·⁻])[-−+]?\d+(?:\.\d+)?(?:·10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)?(?![\w.]*\w)")


# ---------------------------------------------------------------------------------------------- the page
def test_the_page_holds_the_figures_tables_commands_and_sections(quick):
    out, report = quick
    page = _page(out)
    text = " ".join(page.parts)
    assert len(page.images) >= 8 and all(src.startswith("data:image/png;base64,") for src in page.images)
    assert page.tables >= 3
    figures = [item for s in report["sections"] for item in s["items"] if item["kind"] == "figure"]
    assert len(figures) == page.figures == len(page.images)
    for f in figures:  # every figure names its command(s), and the PNG and CSV are beside the page
        assert f["commands"] and all(c.startswith("gshlab ") for c in f["commands"])
        assert all(c in page.pres for c in f["commands"])
        assert (out / f["file"]).stat().st_size > 0 and pd.read_csv(out / f["csv"]).shape[0] > 0
    for words in ("flow surface", "critical state", "dilatancy", "provenance", "stress–dilatancy", "bound surface",
                  "sensitivity", "audit", "phase transformation", "K0", "CSR"):
        assert words.lower() in text.lower(), words
    assert f"gshlab {report['gshlab_version']}" in text
    html = re.sub(r'src="data:[^"]*"', "", (out / "index.html").read_text(encoding="utf-8"))
    assert report["command"] in html
    assert "http" not in html and "<script" not in html  # nothing to fetch: the page needs no network
    assert not re.search(r"\b(nan|inf|infinity)\b", html, re.IGNORECASE)


def test_the_page_is_rendered_from_report_json_alone(quick):
    out, _ = quick
    report = json.loads((out / "report.json").read_text())
    assert render_html(report, out) == (out / "index.html").read_text(encoding="utf-8")


def test_every_number_the_page_quotes_is_in_report_json(quick):
    out, report = quick
    known = {v["text"].lstrip("+-−") for v in report["numbers"].values()}
    page = _page(out)
    tokens = [m.group(0) for m in NUMBER.finditer("\n".join(page.parts))]
    assert len(tokens) > 300
    missing = sorted({t for t in tokens if t.lstrip("+-−") not in known})
    assert not missing, missing[:20]
    for key, v in report["numbers"].items():  # each with a finite value and where it comes from
        assert isinstance(v["value"], float) and v["text"], key


def _number(report, key):
    return report["numbers"][key]


def test_a_sample_of_the_numbers_equals_the_single_commands(quick, tmp_path):
    """Rerun, as single commands of the command line, what a few of the page's numbers come from: a comparison
    (its --metrics), a sweep point (the single test with the point's options), a cycles-to-liquefaction count and a
    sensitivity value — the same numbers to the last digit of the page."""
    out, report = quick
    # the comparison's own command, run again in a fresh folder: its metrics table
    n = _number(report, "drained.metrics.phi_peak_deg.vw+igs")
    words = shlex.split(n["command"])[1:]
    (tmp_path / "runs").mkdir()
    _gshlab(words, tmp_path)
    m = pd.read_csv(tmp_path / "runs" / "triaxial_metrics.csv")
    row = m[(m.metric == "phi_peak_deg") & (m.model == "vw+igs")]
    assert f"{float(row.value.iloc[0]) * n['scale']:.4g}" == n["text"]
    # a sweep point = the single triaxial test with the point's options (metrics as gshlab.tests_lab.metrics has them)
    from gshlab.tests_lab.metrics import triaxial_numbers

    key = "drained.sweep.vw+igs.p0=200.e0=0.8"
    phi = _number(report, f"{key}.phi_peak_deg")
    points = report["commands"][[c["command"] for c in report["commands"]].index(phi["command"])]["options"]["points"]
    _gshlab(["triaxial", "--model", "vw+igs", "--material", MATERIAL, "--p0", "200", "--e0", "0.8", "--points",
             str(points), "--csv", "single.csv"], tmp_path)
    g = pd.read_csv(tmp_path / "single.csv")
    v, _ = triaxial_numbers({c: g[c].to_numpy() for c in g.columns})
    assert f"{v['phi_peak_deg']:.2f}" == phi["text"]
    assert f"{100 * v['eps_v_end']:+.2f}" == _number(report, f"{key}.eps_v_end")["text"]
    # cycles to liquefaction of one CSR
    liq = _number(report, "csr_n.vw+igs.csr=0.2.N_liq")
    cycles = str(int(_number(report, "csr_n.cycles")["value"]))
    _gshlab(["dss", "--model", "vw+igs", "--material", MATERIAL, "--undrained", "--cyclic", "--csr", "0.2",
             "--cycles", cycles, "--json", "liq.json"], tmp_path)
    meta = json.loads((tmp_path / "liq.json").read_text())
    assert meta["liquefaction"][0]["N_liq"] == int(liq["value"])
    # a sensitivity value: K0 of the oedometer with one parameter moved
    k0 = _number(report, "sensitivity.vw+igs.hs.K0_end_of_loading.2")
    from gshlab.tests_lab.metrics import oedometer_numbers

    _gshlab(["oedometer", "--model", "vw+igs", "--material", MATERIAL, "--sigma0", "100,50", "--sigma-max", "400",
             "--points", "20", "--param", f"hs={k0['parameter_value']!r}", "--csv", "oed.csv"], tmp_path)
    g = pd.read_csv(tmp_path / "oed.csv")
    v, _ = oedometer_numbers({c: g[c].to_numpy() for c in g.columns})
    assert f"{v['K0_end_of_loading']:.4g}" == k0["text"]


def test_every_command_shown_is_what_the_report_ran(quick):
    """Each command line on the page, parsed by the gshlab command line itself, gives exactly the options (checked
    and with their defaults) the report ran it with."""
    from gshlab.cli import cli
    from gshlab.cli.options import given_options
    from gshlab.cli.studies import SWEEP_OWN
    from gshlab.tests_lab.catalog import COMPARE, TESTS

    out, report = quick
    seen = set()
    for c in report["commands"]:
        if c["kind"] == "materials":
            assert c["words"][:3] == ["materials", c["test"], "--json"]
            continue
        words = c["words"]
        group = cli
        ctx = None
        while hasattr(group, "commands"):  # down the groups: compare, sweep
            name, words = words[0], words[1:]
            group = group.commands[name]
        ctx = group.make_context(group.name, list(words))
        kw = dict(ctx.params)
        test = (COMPARE if c["kind"] == "compare" else TESTS)[c["test"]]
        if c["kind"] == "sweep":
            own = {k: kw.pop(k, None) for k in SWEEP_OWN}
            grid = {g.split("=", 1)[0].replace("-", "_"): [float(x) for x in g.split("=", 1)[1].split(",")]
                    for g in own["grid"]}
            assert grid == {k: [float(x) for x in v] for k, v in c["grid"].items()}
            assert own["jobs"] == "1" and own["csv"] == c["files"]["csv"]
        else:
            assert all(kw.get(k) == f for k, f in c["files"].items()), (kw, c["files"])
        given_cli, given_api = given_options(test, kw), dict(c["options"])
        if c["kind"] == "sweep":  # bound at the first point of the grid (an option, or a parameter)
            names = {o.name for o in test.inputs}
            for k, values in c["grid"].items():
                if k in names:
                    given_cli[k], given_api[k] = str(grid[k][0]), values[0]
                else:
                    given_cli.setdefault("params", {})[k] = grid[k][0]
                    given_api.setdefault("params", {})[k] = values[0]
        cli_values = test.bind(given_cli, "cli")
        api_values = test.bind(given_api, "api")
        for v in (cli_values, api_values):
            v.pop("_given")
            v.pop("_source")
        assert cli_values == api_values, c["command"]
        seen.add(c["kind"])
    assert seen == {"lab", "compare", "sweep"}


def test_a_rerun_gives_the_same_numbers(quick, tmp_path):
    out, report = quick
    again = run_report(tmp_path / "again", MATERIAL, quick=True, sections=["dss"])
    keys = [k for k in again["numbers"] if not k.startswith(("cost.", "audit."))]  # the cost differs, by design
    assert any(k.startswith("dss.metrics") for k in keys) and any(k.startswith("csr_n.") for k in keys)
    for k in keys:
        assert again["numbers"][k]["text"] == report["numbers"][k]["text"], k


# ---------------------------------------------------------------------------------------------- the folder
def test_bad_input_is_refused_before_anything_runs(tmp_path, capfd, monkeypatch):
    from gshlab.cli import main

    monkeypatch.chdir(tmp_path)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    cases = [["--material", "nope", "--out", "a"], ["--model", "nope", "--out", "b"], ["--out", str(other)],
             ["--out", "-"], ["--out", str(tmp_path / "no" / "such" / "place")],
             ["--material", "vw=karlsruhe,gsh=nope", "--out", "c"],
             ["--material", "ham-river", "--out", "d"], []]  # ham-river: no vw, no kolymbas set
    for args in cases:
        with pytest.raises(SystemExit) as exit_:
            main(["report", "--quick", *args])
        err = capfd.readouterr().err
        lines = err.strip().splitlines()
        assert exit_.value.code == 2 and len(lines) == 1 and lines[0].startswith("Error:"), (args, err)
    assert (other / "notes.txt").read_text() == "keep me" and len(list(other.iterdir())) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["mine"]  # nothing written, no temporary folder left


def test_an_earlier_report_is_replaced_and_a_failed_one_never(tmp_path, monkeypatch):
    import gshlab.studies.report as report_module

    def note(rep):  # a section that runs nothing: the folder's handling is what is tested here
        rep.section("note", "1. A note")
        rep.text("nothing run")

    def broken(rep):
        raise ReportError("a section could not be built")

    out = tmp_path / "r"
    monkeypatch.setattr(report_module, "SECTIONS", (note,))
    first = run_report(out, MATERIAL, quick=True)
    assert json.loads((out / "report.json").read_text())["kind"] == first["kind"]
    before = (out / "index.html").read_bytes()
    monkeypatch.setattr(report_module, "SECTIONS", (note, broken))
    with pytest.raises(ReportError):
        run_report(out, MATERIAL, quick=True)
    assert (out / "index.html").read_bytes() == before  # untouched
    assert (tmp_path / "r.partial" / "runs").is_dir()  # what was made, labelled
    monkeypatch.setattr(report_module, "SECTIONS", (note,))
    run_report(out, MATERIAL, quick=True)  # an earlier report is replaced by a complete new one
    assert (out / "index.html").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    (out / "runs" / "mine.txt").write_text("keep me")  # a file the report did not write: never deleted
    with pytest.raises(InputError, match="files it did not write"):
        run_report(out, MATERIAL, quick=True)
    assert (out / "runs" / "mine.txt").read_text() == "keep me"


# ---------------------------------------------------------------------------------------------- a real browser
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
DRIVER = shutil.which("chromedriver")


def test_the_page_loads_in_a_headless_browser(quick, tmp_path):
    """Every image loaded (natural width > 0), no console errors, every table visible — in headless Chromium driven
    by selenium, offline (the page needs no network)."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install selenium)")
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("no Chromium with chromedriver installed (apt-get install chromium chromium-driver)")
    out, report = quick
    opts = Options()
    opts.binary_location = CHROMIUM
    for arg in ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage",
                f"--user-data-dir={tmp_path / 'profile'}"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        driver.set_page_load_timeout(60)
        driver.get((out / "index.html").resolve().as_uri())
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight]);")
        assert len(images) >= 8 and all(ok and w > 0 and h > 0 for ok, w, h in images), images
        tables = driver.execute_script(
            "return Array.from(document.querySelectorAll('table')).map(t => "
            "[t.getBoundingClientRect().width, t.getBoundingClientRect().height, getComputedStyle(t).visibility]);")
        assert len(tables) >= 3 and all(w > 0 and h > 0 and v == "visible" for w, h, v in tables), tables
        errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
        assert not errors, errors
        assert driver.title == report["title"]
    finally:
        driver.quit()
