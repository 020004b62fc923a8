"""Example scripts imported by their path for the tests (a helper module, not a test file).

The examples are scripts, not a package, and one of them is named build.py, which an
installed package named `build` would shadow on a plain import."""
from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def example(relative: str):
    """The module examples/<relative> (e.g. "vpp_cosim/build.py"), executed afresh."""
    path = EXAMPLES / relative
    name = "example_" + relative.removesuffix(".py").replace("/", "_")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
