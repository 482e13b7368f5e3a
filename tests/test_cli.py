"""The command line (granpost/cli.py): scenes, simulate, coarse-grain."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run_cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "granpost", *args], cwd=ROOT,
                          capture_output=True, text=True, **kw)


def test_cli_lists_scenes():
    res = _run_cli(["scenes"])
    assert res.returncode == 0
    assert "thermal-walls-300" in res.stdout and "periodic-elastic-3d" in res.stdout


def test_cli_bad_override_names_key(tmp_path):
    res = _run_cli(["simulate", "thermal-walls-300", "--out", str(tmp_path / "x.h5md"),
                    "--set", "walls.y_low.temperature=-1", "--quiet"])
    assert res.returncode == 2
    assert "walls.y_low.temperature" in res.stderr and "positive" in res.stderr
    assert not (tmp_path / "x.h5md").exists()


def test_cli_coarse_grain(small_run, tmp_path, capsys):
    from granpost.cli import main

    out = tmp_path / "c.nc"
    rc = main(["coarse-grain", str(small_run[0]), "--cells", "4", "4", "--quantities", "fields,temperature",
               "--snapshots", "0:30", "--out", str(out), "--quiet"])
    assert rc == 0 and out.exists()
    assert main(["coarse-grain", str(small_run[0]), "--cells", "4", "--out", str(out), "--quiet"]) == 2
    assert "give 2 counts" in capsys.readouterr().err


def test_cli_help_lists_every_quantity():
    from granpost.coarse import QUANTITIES

    res = _run_cli(["coarse-grain", "--help"])
    assert res.returncode == 0
    for q in QUANTITIES:
        assert q in res.stdout, q
