"""The software a run was computed with, as written into its recording and summary.

The closed loop is chaotic: a last-bit difference anywhere (another DART release's contact
solver, another numpy's summation order, another OpenCV's interpolation weights) grows into
another path within tens of seconds. Same scenario + same seed gives the same trajectory bit for
bit only with the same versions of the numerical libraries (measured: ``dartpy`` 6.19.5 and
6.20.0 give 21.6 m and 18.6 m for the demo run), so every run records them, and
``constraints.txt`` pins the set the documented results were computed with.
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata

#: the distributions whose versions can change a run's numbers, in the order recorded
NUMERICAL_PACKAGES = (
    "dartpy",
    "numpy",
    "opencv-python-headless",
    "moderngl",
    "glcontext",
    "pyfastnoiselite",
    "vnoise",
    "trimesh",
    "eclipse-zenoh",
    "protobuf",
    "mcap",
)


def package_version(name: str) -> str:
    """The installed version of distribution ``name``, or ``"not installed"``."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


@functools.cache
def _environment() -> tuple[tuple[str, str], ...]:
    return (
        ("python", platform.python_version()),
        ("platform", platform.platform()),
        *((name, package_version(name)) for name in NUMERICAL_PACKAGES),
    )


def software_environment() -> dict[str, str]:
    """Python, the platform and the version of every :data:`NUMERICAL_PACKAGES` entry, as
    strings (``{"python": "3.11.7", "platform": "Linux-...-x86_64", "dartpy": "6.20.0", ...}``).
    Looked up once per process (the recording and the summary both write it); a fresh dict
    each call."""
    return dict(_environment())
