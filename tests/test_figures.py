"""The thesis's figures (granpost/figures): specs against the thesis's list, drawing without pyplot."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr

from granpost.figures import SPECS, caption_text, draw, write_captions
from granpost.figures.specs import figure_number

ROOT = Path(__file__).resolve().parents[1]
with open(ROOT / "tests/data/thesis_figures.tsv", newline="") as fh:
    THESIS = {row["number"]: row["caption"] for row in csv.DictReader(fh, delimiter="\t")}

#: figures whose panels still differ from the thesis's (each is an item of the issue `figures`)
PANELS_DIFFER = {"7.25": "two panels, as 4.27 (p against n T2; p/(n T2) against Carnahan-Starling); the thesis has one"}


def _tags(text):
    return sorted(set(re.findall(r"\(([a-f])\)", text)))


def test_every_figure_is_one_of_the_thesis():
    assert len(THESIS) == 94
    missing = [name for name in SPECS if "title" not in SPECS[name] and figure_number(name) not in THESIS]
    assert not missing
    # granpost's own figures (a title of their own) stand beside one of the thesis's and say so
    for name in (n for n in SPECS if "title" in SPECS[n]):
        base = ".".join(figure_number(name).split(".")[:2])
        assert base in THESIS and SPECS[name]["title"].startswith(f"Beside figure {base} (granpost)"), name


@pytest.mark.parametrize("name", sorted(n for n in SPECS if "title" not in SPECS[n]))
def test_panel_tags_are_the_thesis(name):
    number = figure_number(name)
    thesis, ours = _tags(THESIS[number]), _tags(SPECS[name]["caption"])
    if number in PANELS_DIFFER:
        assert thesis != ours, f"{number} now matches the thesis: drop it from PANELS_DIFFER"
    else:
        assert thesis == ours, (number, thesis, ours)


def test_specs_import_no_plotting_library():
    code = ("import sys, granpost.figures, granpost.figures.specs; "
            "sys.exit(1 if 'matplotlib' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def test_captions_written_from_the_specs(tmp_path):
    paths = write_captions(tmp_path)
    assert set(paths) == set(SPECS)
    assert paths["fig_4_27"].read_text() == caption_text("fig_4_27")
    assert paths["fig_4_27"].read_text().startswith("Figure 4.27 of the thesis. ")
    mtime = paths["fig_4_27"].stat().st_mtime_ns
    write_captions(tmp_path)  # unchanged captions are not rewritten (no spurious reruns)
    assert paths["fig_4_27"].stat().st_mtime_ns == mtime


@pytest.mark.parametrize("name", [n for n, s in SPECS.items() if not s["inputs"]])
def test_analytic_figures_draw(name, tmp_path):
    png = draw(name, {}, tmp_path / f"{name}.png")
    assert png.stat().st_size > 5000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with xr.open_dataset(png.with_suffix(".nc")) as data:
        assert data.attrs["caption"] == SPECS[name]["caption"]
        assert int(data.attrs["panels"]) >= 1


def test_unknown_figure_and_missing_inputs(tmp_path):
    with pytest.raises(ValueError, match="no figure 'fig_9_9'"):
        draw("fig_9_9", {}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="fig_4_27 needs equal"):
        draw("fig_4_27", {}, tmp_path / "x.png")


def test_report_captions_are_valid_restructured_text():
    """Captions are plain text; the report reads them as reStructuredText, where ``|Er2|`` is a
    substitution reference (a Docutils error box) unless escaped."""
    import io

    import docutils.core

    from granpost.figures.specs import SPECS, caption_text

    def messages(text):
        doc = docutils.core.publish_doctree(text, settings_overrides={"report_level": 2, "halt_level": 5,
                                                                      "warning_stream": io.StringIO()})
        return [m.astext() for m in doc.findall() if m.tagname in ("system_message", "problematic")]

    assert messages("the |Er2| of the Euler estimator")  # the check sees what the report would
    for name in SPECS:
        text = caption_text(name)
        assert not messages(text), (name, messages(text))
        assert "Er2" not in SPECS[name]["caption"] or "\\|Er2\\|" in text


def test_snapshot_draws_its_runs_cells_and_the_periodic_images(tmp_path):
    """5.1 draws the grid of the run it shows (3 x 3 cells of the few-disc box, passed by the
    workflow from the run's config), and 4.1 draws a disc crossing the periodic wall on both sides."""
    import granpost
    import importlib

    import numpy as np

    D = importlib.import_module("granpost.figures.draw")
    from granpost.figures.specs import SPECS

    out = tmp_path / "few.h5md"
    granpost.simulate("few-discs-12", out, progress=False, updates={"time.equilibrate": 1.0, "time.end": 3.0})
    spec = dict(SPECS["fig_5_1"], cells=[3, 3])
    fig, _ = D._snapshot(spec, {"run_few": str(out)})
    ax = fig.axes[0]
    box = granpost.open_run(out).scene.box
    lines = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    assert len(lines) == 2 * 4  # 3 x 3 cells: 4 lines per axis
    xs = sorted({round(float(ln.get_xdata()[0]), 9) for ln in lines if ln.get_xdata()[0] == ln.get_xdata()[1]})
    np.testing.assert_allclose(xs, np.linspace(0, box[0], 4))
    run = granpost.open_run(out)
    pos = run.snapshots.position[run.n_snapshots // 2].values
    R = run.scene.diameter / 2
    crossing = sum(1 for p in pos if run.scene.periodic[0] and (p[0] < R or p[0] > box[0] - R))
    assert crossing > 0 and len(ax.patches) == len(pos) + crossing


def test_texts_outside_the_canvas_are_found():
    """The layout check behind every figure (the workflow test asserts none for each): a text that
    sticks out is named; tick labels of ticks beyond the view limits, never drawn, are not."""
    from matplotlib.figure import Figure

    from granpost.figures.draw import texts_outside

    fig = Figure(figsize=(3, 2), layout="constrained")
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("t")
    ax.set_xlim(0.1, 0.9)  # the locator still makes labels for 0 and 1, outside the view
    assert texts_outside(fig) == []
    fig.text(0.95, 0.5, "a label that runs off the right edge")
    assert texts_outside(fig) == ["a label that runs off the right edge"]
