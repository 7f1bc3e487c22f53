"""Where the tests find the checkout's files, and whether they test an installed package.

``ROOT`` is the checkout (the folder above ``tests/``): committed results, models, scripts and
docs are read from there, never through ``jaxenergy.__file__``. With
``JAXENERGY_TEST_INSTALLED=1`` (CI, ``make test INSTALLED=1``) the package under test is the
one installed in the interpreter's site-packages from the wheel; ``tests/conftest.py`` fails
the run if ``jaxenergy`` was imported from anywhere else, and subprocesses get no source path.
"""

from __future__ import annotations

import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS = os.path.join(ROOT, "tests", "models")
RESULTS = os.path.join(ROOT, "experiments", "results")
INSTALLED = os.environ.get("JAXENERGY_TEST_INSTALLED") == "1"


def source_pythonpath() -> str:
    """The PYTHONPATH a subprocess needs to import the package under test: the checkout when
    testing the tree, nothing extra when testing the installed package."""
    extra = os.environ.get("PYTHONPATH", "")
    if INSTALLED:
        return extra
    return ROOT + (os.pathsep + extra if extra else "")
