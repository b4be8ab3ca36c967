"""The registry of component types: what a scenario's ``component: NAME`` can name.

A type is a Python entry point in the group ``hector.components`` whose name is the type and
whose value is the class, ``package.module:Class`` (a :class:`components.sdk.protocol.Component`
subclass). The project registers its own blocks so (``pyproject.toml``,
``[project.entry-points."hector.components"]``), and any installed package adds its own the
same way, without editing this project::

    # the other package's pyproject.toml
    [project.entry-points."hector.components"]
    my_block = "my_package.block:MyBlock"

after which a scenario may say ``component: my_block``. The classes are not imported here:
only the names and the ``module:Class`` text are read (an entry point's class is imported when
a scenario uses it).

In a checkout the project's own types keep the order of its ``pyproject.toml`` (the installed
metadata lists them by name), and where the installed metadata predates its entry points
(``pip install -e .`` not run again) they are read from there.
A name registered twice keeps the project's class, then the first distribution's in name order.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

#: the entry-point group of component types
GROUP = "hector.components"
#: this project's distribution name (its entry points are the built-ins)
PROJECT = "hector-cosim"
_PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


@dataclass(frozen=True)
class Registration:
    """One component type: ``name`` (as a scenario writes it), ``class_spec``
    (``package.module:Class``) and the distribution that registers it."""

    name: str
    class_spec: str
    distribution: str

    def __str__(self) -> str:
        return f"{self.name} ({self.distribution})"


def _normal(name: str) -> str:
    return name.lower().replace("_", "-")


def _from_pyproject() -> list[Registration]:
    """The project's own types from its ``pyproject.toml`` (a checkout), or none."""
    try:
        data = tomllib.loads(_PYPROJECT.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return []
    if _normal(data.get("project", {}).get("name", "")) != PROJECT:
        return []
    table = data["project"].get("entry-points", {}).get(GROUP, {})
    return [Registration(name, spec, PROJECT) for name, spec in table.items()]


def registrations() -> list[Registration]:
    """Every registered type: the project's first (in its own order), then the other
    distributions' in name order; a duplicate name is left out."""
    own: list[Registration] = []
    others: list[Registration] = []
    for entry in metadata.entry_points(group=GROUP):
        distribution = entry.dist.name if entry.dist is not None else "?"
        target = own if _normal(distribution) == PROJECT else others
        target.append(Registration(entry.name, entry.value, distribution))
    declared = _from_pyproject()
    if not own:  # stale metadata of a checkout
        own = declared
    else:  # installed metadata lists them by name: a checkout keeps its pyproject.toml's order
        order = {r.name: i for i, r in enumerate(declared)}
        own.sort(key=lambda r: (order.get(r.name, len(order)), r.name))
    others.sort(key=lambda r: (_normal(r.distribution), r.name))
    found: dict[str, Registration] = {}
    for registration in own + others:
        found.setdefault(registration.name, registration)
    return list(found.values())


def component_types() -> dict[str, str]:
    """``{type name: "package.module:Class"}`` of every registered type (:func:`registrations`)."""
    return {r.name: r.class_spec for r in registrations()}


def listing() -> str:
    """The registered types as one line, each with its distribution: ``dynamics
    (hector-cosim), ..., my_block (my-package)``."""
    return ", ".join(str(r) for r in registrations())


def import_fix(spec: str, error: BaseException | None = None) -> str:
    """The fix for a ``module:Class`` whose module does not import: ``PYTHONPATH=.`` where the
    module is a file or package of this folder (Python does not look there for a command);
    for another ``error`` than a missing module (no such class), to check the names."""
    if error is not None and not isinstance(error, ModuleNotFoundError):
        return "check the module and class"
    top = spec.partition(":")[0].split(".")[0]
    if Path(f"{top}.py").is_file() or Path(top, "__init__.py").is_file():
        return f"{top} is in this folder: run with PYTHONPATH=. (e.g. PYTHONPATH=. hector ...)"
    return "check the module name, or install the package that holds it"
