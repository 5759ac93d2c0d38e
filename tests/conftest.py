"""Test-suite hooks: the optional extras' markers.

A test marked ``dask`` or ``fem`` needs the ``lcegait[dask]`` / ``lcegait[fem]`` extra.  Without
it the test is skipped, except under ``LCEGAIT_REQUIRE_EXTRAS=1`` (set by ``make test``, which
installs the extras): there a missing extra fails the test, so CI cannot pass by skipping.
"""

from __future__ import annotations

import importlib.util
import os

import pytest

#: marker -> the module its extra provides
EXTRA_MODULES = {"dask": "distributed", "fem": "skfem"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    required = os.environ.get("LCEGAIT_REQUIRE_EXTRAS") == "1"
    for marker, module in EXTRA_MODULES.items():
        if importlib.util.find_spec(module) is not None:
            continue
        reason = f"needs the lcegait[{marker}] extra (module {module!r} is not installed)"
        marked = [item for item in items if marker in item.keywords]
        if marked and required:
            raise pytest.UsageError(f"{len(marked)} tests {reason}; LCEGAIT_REQUIRE_EXTRAS=1")
        for item in marked:
            item.add_marker(pytest.mark.skip(reason=reason))
