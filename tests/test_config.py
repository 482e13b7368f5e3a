"""The workflow configuration's checks (granpost/config.py): every error at dry-run time, by key."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from granpost.config import ConfigError, check_config

ROOT = Path(__file__).resolve().parents[1]
BASE = yaml.safe_load((ROOT / ".test/config.yaml").read_text())
NEEDED = [("main", "fig_4_27"), ("few", "fig_5_1"), ("few", "fig_5_2")]


def _with(change):
    cfg = copy.deepcopy(BASE)
    change(cfg)
    return cfg


def test_the_shipped_configurations_pass():
    for path in ("config/config.yaml", ".test/config.yaml", "config/thesis.yaml"):
        cfg = yaml.safe_load((ROOT / path).read_text())
        check_config(cfg, NEEDED)


@pytest.mark.parametrize("change, match", [
    (lambda c: c["runs"]["main"].update(scene="no-such-scene"), r"runs\.main\.scene: .*no-such-scene"),
    (lambda c: c["runs"]["main"]["set"].update({"time.edn": 3.0}), r"runs\.main\.set: .*time\.edn"),
    (lambda c: c["runs"]["main"]["set"].update({"time.end": -1.0}), r"runs\.main\.set: .*time\.end"),
    (lambda c: c.update(cells=[5, 5, 5]), r"cells: run 'main' is 2-D .* give 2 cell counts, got \[5, 5, 5\]"),
    (lambda c: c["runs"]["few"].update(cells=[3, 3, 3]), r"runs\.few\.cells: run 'few' is 2-D"),
    (lambda c: c["runs"].update({"../../escape": {"scene": "few-discs-12"}}), r"runs\.\.\./\.\./escape: a run name"),
    (lambda c: c["runs"].pop("main"), r"runs\.main: missing; fig_4_27 read it"),
    (lambda c: c["crosscheck"].update(run="mian"), r"crosscheck\.run: no run named 'mian'"),
    (lambda c: c["crosscheck"].update(steps_per_contact=5), r"crosscheck: run 'main' cannot be a LAMMPS run: "
                                                            r"steps_per_contact: 5 steps"),
    (lambda c: c["crosscheck"].update(blocks=40), r"crosscheck\.blocks: 40 blocks need at least 80 snapshots"),
    (lambda c: c["structure"]["runs"].append("nope"), r"structure\.runs: no run named 'nope'"),
])
def test_bad_configurations_name_the_key(change, match):
    with pytest.raises(ConfigError, match=match):
        check_config(_with(change), NEEDED)


def test_dry_run_fails_with_the_key(tmp_path):
    cfg = _with(lambda c: c["runs"]["main"]["set"].update({"time.edn": 3.0}))
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    res = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--configfile", str(path)], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode != 0
    out = res.stdout + res.stderr
    assert "ConfigError" in out and "runs.main.set" in out and "time.edn" in out


def test_run_notes_give_system_cells_and_window():
    from granpost.config import run_note

    config = {"cells": [19, 19], "runs": {
        "main": {"scene": "thermal-walls-300", "set": {"time.equilibrate": 50.0, "time.end": 150.0}},
        "vib": {"scene": "vibrated-box-400", "cells": [19, 19, 1]},
        "per": {"scene": "periodic-elastic-2d", "set": {"time.end": 50.0}}}}
    assert run_note(config, "main") == (
        "Run main: 300 discs, phi = 0.589, thermal walls T1 = 1 (bottom), T2 = 5 (top), periodic in x, "
        "q = 0.01; 19 x 19 cells; t in [50, 150] (the thesis's: [100, 1100]).")
    # the thesis's own window: nothing to add; plates, gravity, 3D cells
    assert run_note(config, "vib").endswith("vibrating plates, periodic in x and y, g = 1, q = 0.02; "
                                            "19 x 19 x 1 cells; t in [100, 1100].")
    # a scene that is not the thesis's has no thesis window to quote
    assert run_note(config, "per", cells="snapshots").endswith("fully periodic, elastic; snapshots; t in [10, 50].")
