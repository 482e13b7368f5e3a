"""The variable registry (granpost/coarse/registry.py): units, lookup, docs and what a dataset writes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import granpost
from granpost.coarse import registry

ROOT = Path(__file__).resolve().parents[1]
# a UDUNITS-style product of the three reduced base units with integer exponents
UNIT = re.compile(r"^(1|((grain_mass|diameter|time)(-?[0-9]+)?)( (grain_mass|diameter|time)(-?[0-9]+)?)*)$")


def test_docs_table_is_the_registry():
    doc = (ROOT / "docs/fields.md").read_text()
    table = doc.split("<!-- registry:start -->\n")[1].split("\n<!-- registry:end -->")[0]
    assert table == registry.markdown_table()


@pytest.mark.parametrize("d", [2, 3])
def test_units_parse_and_scale_with_dimension(d):
    for name, var in registry.VARIABLES.items():
        assert UNIT.match(registry.units(var, d)), (name, registry.units(var, d))
    # a pressure is a force per length (2D) or area (3D); a density per area or volume
    assert registry.units(registry.VARIABLES["pressure_kinetic"], d) == (
        "grain_mass time-2" if d == 2 else "grain_mass diameter-1 time-2")
    assert registry.units(registry.VARIABLES["mass_density_mean"], d) == f"grain_mass diameter-{d}"


def test_lookup_of_suffixed_and_family_names():
    assert registry.attrs("mass_point", 2)["long_name"] == "mass in the cell (point kernel)"
    assert registry.attrs("momentum_flux_euler", 2)["long_name"].endswith("(Euler estimator)")
    assert "y_low wall" in registry.attrs("pressure_wall_y_low", 2)["long_name"]
    assert registry.attrs("pressure_collisional_ik_elastic", 2)["long_name"].endswith("elastic part (B.5, B.16)")
    assert "collisional part ik_volume" in registry.attrs("p_ik_volume", 3)["long_name"]
    with pytest.raises(KeyError, match="not in the variable registry"):
        registry.lookup("no_such_variable")


def test_every_written_variable_is_registered(tmp_path):
    doc = dict(name="reg", dimension=2, box=[8.0, 8.0], periodic=[True, False], particles=dict(count=20, diameter=1.0),
               restitution=0.9, gravity=0.5, walls=dict(y_low=dict(kind="thermal", temperature=1.0),
                                                        y_high=dict(kind="hard")),
               initial=dict(kind="random", temperature=1.0, seed=1), time=dict(end=2.0, snapshot_every=0.2))
    path = tmp_path / "r.h5md"
    granpost.simulate(granpost.Scene.from_dict(doc), path, progress=False)
    ds = granpost.coarse_grain(path, (4, 4), "fields,balance,temperature,pressure,heat_flux,viscosity",
                               estimator="both", kernel="both")
    for name, da in ds.data_vars.items():
        want = registry.attrs(name, 2)
        assert da.attrs["units"] == want["units"], name
        # the written long name is the registry's, with its placeholders filled in
        pattern = ".+".join(re.escape(part) for part in re.split(r"\{\w+\}", want["long_name"]))
        assert re.fullmatch(pattern, da.attrs["long_name"]), (name, da.attrs["long_name"])
        assert UNIT.match(da.attrs["units"]), (name, da.attrs["units"])
