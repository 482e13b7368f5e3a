"""The Snakemake workflow: schema, lint, dry runs, and the tiny end-to-end case (.test/config.yaml)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from granpost.figures import SPECS

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def _smk(args, cwd=ROOT, **kw):
    return subprocess.run(SNAKEMAKE + args, cwd=cwd, capture_output=True, text=True, **kw)


def _validate(cfg):
    from snakemake.utils import validate

    validate(cfg, schema=str(ROOT / "workflow/schemas/config.schema.yaml"))


@pytest.mark.parametrize("path,value,match", [
    (("cells",), [0, 5], "cells"),
    (("quantities",), "fields,presure", "quantities"),
    (("runs", "main", "cells"), [19], "cells"),
    (("runs", "main", "scene"), None, "scene"),
    (("chunks",), 0, "chunks"),
    (("colour",), "blue", "colour"),
])
def test_schema_rejects_bad_values_by_name(path, value, match):
    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    _validate(cfg)  # the shipped one passes
    node = cfg
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    from snakemake_interface_common.exceptions import WorkflowError

    with pytest.raises(WorkflowError, match=match):
        _validate(cfg)


def test_lint_and_dry_runs():
    res = _smk(["--lint"])
    assert res.returncode == 0, res.stdout + res.stderr
    for extra in ([], ["--configfile", "config/thesis.yaml"], ["--profile", "profiles/slurm", "--jobs", "10"]):
        res = _smk(["-n", "--forceall", "-c1", *extra])
        assert res.returncode == 0, (extra, res.stderr[-2000:])
        assert "fig_4_27" in res.stdout and "fig_5_8" in res.stdout
    # one figure by name
    res = _smk(["-n", "--forceall", "-c1", "fig_4_27"])
    assert res.returncode == 0 and "coarse_grain" in res.stdout and "fig_4_31" not in res.stdout


# what each kind of figure must hold: its panels and the series behind it
EXPECT = {
    "exact_crossing": (1, None), "exact_single": (1, {"f_rho", "g_rho", "closed_form"}),
    "exact_two_disc": (1, {"f_p", "g_p"}), "snapshot": (1, {"position", "velocity"}),
    "com": (2, {"center_of_mass", "center_of_mass_point"}), "cell_series": (2, {"central", "upper", "central_point"}),
    "profile_stats": (2, {"mean", "std", "mean_point", "std_point"}), "quiver": (None, None),
    "balance_terms": (2, {"change", "sum_of_the_terms", "euler_sum_of_the_terms"}),
    "balance_error_series": (2, {"euler", "exact", "change"}),
    "error_dt": (None, None), "temperature_profile": (2, None), "temperature_map": (1, {"T2"}),
    "pressure_grids": (2, None), "pressure_components": (4, None),
    "eos": (2, {"p_thesis", "p_ik", "eos_thesis", "eos_ik", "eos_reference"}), "eta_profile": (1, None),
    "maps": (None, None), "balance_panels": (4, None), "side_view": (1, {"position"}),
    "balance_split": (None, None), "eta_components": (None, None), "split_profiles": (None, None),
    "kernel_transform": (1, {"G", "G_squared"}),
    "gk_cells": (2, {"cell_side", "eta_gk_plateau", "eta_gk_half_series", "eta_box", "eta_transverse"}),
    "eta_profile_check": (2, {"eta_profile", "eta_profile_error", "averaging_kernel", "eta_transverse", "eta_enskog"}),
}


def _expected(spec):
    """Panels and series of a figure whose layout its spec sets (the cells, components, groups)."""
    panels, names = EXPECT[spec["kind"]]
    kind = spec["kind"]
    if kind == "cell_series":
        a, b = spec.get("cells", ("central", "upper"))
        names = {a, b, f"{a}_point"}
    elif kind == "pressure_components":
        panels = len(spec.get("components", "abcd"))
    elif kind == "balance_split":
        panels, names = len(spec["groups"]), {v for group in spec["groups"] for v, _ in group}
    elif kind == "eta_components":
        panels = len(spec["pairs"])
    elif kind == "split_profiles":
        panels = len(spec["panels"])
    elif kind == "temperature_profile":
        panels = len(spec["inputs"])
    return panels, names


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Every figure of the tiny configuration, in a scratch copy of the workflow."""
    work = tmp_path_factory.mktemp("wf")
    for name in ("Snakefile", "workflow", "config", ".test", "profiles"):
        src = ROOT / name
        (shutil.copytree if src.is_dir() else shutil.copy)(src, work / name)
    res = _smk(["-c2", "--configfile", ".test/config.yaml"], cwd=work)
    assert res.returncode == 0, res.stderr[-4000:]
    res = _smk(["-c1", "--configfile", ".test/config.yaml", "--report", "results/report.html"], cwd=work)
    assert res.returncode == 0, res.stderr[-2000:]
    return work


@pytest.mark.slow  # about 200 s: every figure of the tiny configuration (.ci/run runs it)
def test_end_to_end_every_figure(tiny):
    for name, spec in SPECS.items():
        png = tiny / "results/figures" / f"{name}.png"
        assert png.stat().st_size > 5000, name
        with xr.open_dataset(png.with_suffix(".nc")) as data:
            panels, names = _expected(spec)
            assert data.attrs["caption"] == spec["caption"]
            # every title, label, tick label and legend inside the canvas (draw.texts_outside)
            assert int(data.attrs["text_outside_canvas"]) == 0, name
            if panels is not None:
                assert int(data.attrs["panels"]) == panels, (name, data.attrs["panels"])
            if names is not None:
                assert names <= set(data.data_vars), (name, set(data.data_vars))
            assert len(data.data_vars) >= 1
    assert (tiny / "results/report.html").stat().st_size > 100_000
    # the LAMMPS cross-check: its figure and its table (.test/config.yaml: two contact times)
    assert (tiny / "results/figures/fig_crosscheck.png").stat().st_size > 20_000
    table = (tiny / "results/crosscheck/crosscheck.csv").read_text().splitlines()
    assert len(table) == 4 and table[1].startswith("generator (ED)") and "LAMMPS t_c = 0.005" in table[3]
    # logs per stage, and the time chunks joined (2 chunks in .test/config.yaml)
    assert (tiny / "logs/coarse_grain/main_1.log").exists()
    assert not list((tiny / "results/coarse_grain/chunks").glob("*.nc"))  # temp() chunks removed
    # `seeds: [1, 2]` in .test/config.yaml: two independent runs of one entry
    import granpost

    a, b = (granpost.open_run(tiny / f"results/simulate/elastic_s{s}.h5md") for s in (1, 2))
    assert a.scene.initial["seed"] == 1 and b.scene.initial["seed"] == 2
    assert a.n_events != b.n_events or not (a.snapshots.velocity[1] == b.snapshots.velocity[1]).all()
    assert (tiny / "results/coarse_grain/elastic_s2.nc").exists()


@pytest.mark.slow  # reads the tiny workflow's outputs
def test_chunked_coarse_graining_matches_one_piece(tiny):
    import granpost

    run = tiny / "results/simulate/main.h5md"
    with xr.open_dataset(tiny / "results/coarse_grain/main.nc") as joined:
        whole = granpost.coarse_grain(run, (5, 5), joined.attrs["quantities"], estimator="both", kernel="both")
        # balance terms and accumulators are stored in float64 and join to round-off; cell fields
        # and stresses per snapshot or interval in float32 (relative rounding 6e-8), and the
        # equation of state is a time mean of those
        for v, rtol in (("momentum_residual", 1e-10), ("T2", 1e-10), ("mass", 1e-6),
                        ("pressure_collisional_ik", 1e-6), ("eos_ik", 1e-6)):
            if v != "eos_ik":  # stored as computed, not rounded by the encoding
                assert (joined[v].dtype == np.float32) == (rtol > 1e-10), v
            xr.testing.assert_allclose(joined[v].astype(float), whole[v], rtol=rtol, atol=1e-12)
