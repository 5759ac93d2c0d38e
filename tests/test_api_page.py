"""Every target of docs/api.md resolves the way a user reaches it (issue 13, item 1)."""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

API_PAGE = Path(__file__).resolve().parents[1] / "docs" / "api.md"
DIRECTIVE = re.compile(r"^\.\. auto(function|class|exception)::\s+(\S+)", re.MULTILINE)
# after `import plant` / `import controllers` every name under them is an attribute chain;
# experiments.* is reached by its module path, as the page names it
PACKAGES = ("plant", "controllers")


def targets() -> list[tuple[str, str]]:
    """(directive kind, dotted target) of every autodoc directive on the page."""
    return [(kind, name) for kind, name in DIRECTIVE.findall(API_PAGE.read_text())]


def resolve(dotted: str) -> object:
    """Import the top package, then getattr each part, importing a submodule only if needed.

    Attributes win over submodules (``plant.jsonable`` is the function, not the module).
    """
    parts = dotted.split(".")
    obj: object = importlib.import_module(parts[0])
    for i, part in enumerate(parts[1:], start=2):
        if not hasattr(obj, part):
            importlib.import_module(".".join(parts[:i]))
        obj = getattr(obj, part)
    return obj


def test_the_page_has_targets() -> None:
    found = targets()
    assert len(found) > 100
    assert ("function", "plant.to_statespace") in found or any(
        name.endswith("to_statespace") for _, name in found
    )


@pytest.mark.parametrize(("kind", "dotted"), targets(), ids=[t for _, t in targets()])
def test_target_resolves(kind: str, dotted: str) -> None:
    obj = resolve(dotted)
    if kind == "function":
        assert callable(obj)
    elif kind == "class":
        assert isinstance(obj, type)
    else:
        assert isinstance(obj, type) and issubclass(obj, BaseException)


SCRIPT = """
import importlib, json, sys
missing = []
for dotted in json.loads(sys.argv[1]):
    top, *rest = dotted.split(".")
    obj = importlib.import_module(top)
    try:
        for part in rest:
            obj = getattr(obj, part)
    except AttributeError as exc:
        missing.append(f"{dotted}: {exc}")
print(json.dumps(missing))
"""


def test_package_targets_are_attributes_after_importing_the_package() -> None:
    """In a fresh interpreter, ``import plant`` alone makes ``plant.export.to_statespace`` work."""
    names = [name for _, name in targets() if name.split(".")[0] in PACKAGES]
    root = str(API_PAGE.parents[1])
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(names)],
        capture_output=True,
        text=True,
        check=True,
        cwd=root,
        env={"PYTHONPATH": root, "PATH": ""},
    )
    assert json.loads(out.stdout) == []
