import math

import pytest

from granpost import Scene, SceneError, embedded_scenes, load_scene

BASE = dict(
    name="t", dimension=2, box=[20.0, 20.0], periodic=[True, False],
    particles=dict(count=300, diameter=1.0, mass=1.0), restitution=0.98,
    walls=dict(y_low=dict(kind="thermal", temperature=1.0),
               y_high=dict(kind="thermal", temperature=5.0)),
    initial=dict(kind="lattice", temperature=1.0, seed=1),
    time=dict(equilibrate=1.0, end=2.0, snapshot_every=0.1),
)


def with_(**kw):
    import copy

    d = copy.deepcopy(BASE)
    for key, value in kw.items():
        cur = d
        parts = key.split("__")
        for p in parts[:-1]:
            cur = cur[p]
        if value is None:
            del cur[parts[-1]]
        else:
            cur[parts[-1]] = value
    return d


def test_base_scene_is_valid():
    sc = Scene.from_dict(BASE)
    assert sc.packing_fraction == pytest.approx(300 * math.pi / 4 / 400)
    assert sc.n_snapshots == 11
    assert sc.walls["y_high"].temperature == 5.0
    assert Scene.from_dict(sc.to_dict()) == sc


@pytest.mark.parametrize("doc, key, words", [
    (with_(particles__colour="red"), "particles.colour", "unknown key"),
    (with_(restitutoin=0.9), "restitutoin", "did you mean 'restitution'"),
    (with_(walls__y_high=None), "walls.y_high", "needs a wall"),
    (with_(walls__y_low=dict(kind="thermal", temperature=-1.0)), "walls.y_low.temperature",
     "positive"),
    (with_(initial__temperature=-2.0), "initial.temperature", "negative"),
    (with_(inelasticity=0.01), "restitution", "not both"),
    (with_(particles__count=600), "particles.count", "densest packing"),
    (with_(dimension=4), "dimension", "2 or 3"),
    (with_(box=[20.0]), "box", "2 lengths"),
    (with_(walls__x_low=dict(kind="hard")), "walls.x_low", "periodic"),
    (with_(time__snapshot_every=0.3), "time.snapshot_every", "whole intervals"),
    (with_(walls__y_low=dict(kind="sticky")), "walls.y_low.kind", "hard, thermal or vibrating"),
    (with_(initial__kind="random"), "initial.kind", "dilute"),
])
def test_bad_scene_names_the_key(doc, key, words):
    with pytest.raises(SceneError) as exc:
        Scene.from_dict(doc)
    assert key in str(exc.value)
    assert words in str(exc.value)


def test_embedded_scenes_load():
    names = embedded_scenes()
    for expected in ("thermal-walls-300", "thermal-walls-4800", "few-discs-12",
                     "periodic-elastic-2d", "periodic-elastic-3d"):
        assert expected in names
    for name in names:
        sc = load_scene(name)
        assert sc.name == name


def test_stored_yaml_is_pyyamls_own_text_and_objects():
    """``to_yaml`` and ``from_stored_yaml`` go through libyaml where PyYAML has it: for every
    embedded scene the same text as PyYAML's pure-Python emitter and the same scene back."""
    import yaml

    for name in embedded_scenes():
        sc = load_scene(name)
        text = sc.to_yaml()
        assert text == yaml.safe_dump(sc.to_dict(), sort_keys=False), name
        assert yaml.safe_load(text) == sc.to_dict(), name
        assert Scene.from_stored_yaml(text).to_dict() == sc.to_dict(), name


def test_unknown_scene_name_suggests():
    with pytest.raises(SceneError, match="thermal-walls-300"):
        load_scene("thermal-wall-300")


def test_yaml_exponent_without_sign(tmp_path):
    p = tmp_path / "s.yaml"
    import yaml

    d = with_()
    d["collapse"] = {"max_events_per_particle_per_time": "1.0e6"}
    p.write_text(yaml.safe_dump(d))
    assert Scene.from_yaml(p).max_event_rate == 1.0e6
