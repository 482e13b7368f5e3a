"""Docstrings of the public API: every public function, class and method has one (numpydoc
``Parameters`` where it takes arguments, or each argument named in a one-line docstring)."""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

#: the public API: what these modules export in ``__all__``
PUBLIC = ["granpost", "granpost.coarse", "granpost.geometry", "granpost.transport", "granpost.io", "granpost.figures",
          "granpost.figures.specs", "granpost.scene", "granpost.engine", "granpost.generate", "granpost.initial"]


def _public_objects():
    seen = set()
    for mod_name in PUBLIC:
        mod = importlib.import_module(mod_name)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)) or id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{obj.__module__}.{obj.__qualname__}", obj
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if not attr.startswith("_") and inspect.isfunction(member):
                        yield f"{obj.__module__}.{obj.__qualname__}.{attr}", member


def _problem(obj) -> str | None:
    doc = inspect.getdoc(obj)
    if not doc:
        return "no docstring"
    if inspect.isclass(obj) and issubclass(obj, Exception):
        return None
    try:
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
    except (TypeError, ValueError):
        return None
    params = [p for p in params if not p.startswith("_")]
    if not params or re.search(r"^(Parameters|Attributes)\n-{5,}", doc, re.M):
        return None
    missing = [p for p in params if f"``{p}``" not in doc and f"``**{p}``" not in doc]
    return f"no Parameters section, and {missing} not named in the docstring" if missing else None


def test_public_api_is_documented():
    problems = {name: p for name, obj in _public_objects() if (p := _problem(obj))}
    assert not problems, "\n".join(f"{k}: {v}" for k, v in sorted(problems.items()))


@pytest.mark.parametrize("path", ["granpost/coarse/fields.py", "granpost/coarse/analysis.py", "granpost/geometry/grid.py"])
def test_no_reference_to_documents_outside_the_repository(path):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / path).read_text()
    assert "PHYSICS.md" not in text
