"""Export any component as an FMI co-simulation FMU, built from its description.

``export_fmu(class_spec, out, fmi=3)`` writes one ``.fmu``: the component's variables become
FMU variables (parameters, inputs, outputs; see :mod:`components.sdk.fmi.slave2` for FMI 2.0, where
an array port is one scalar per element, and :mod:`components.sdk.fmi.slave3` for FMI 3.0, where it
is an array variable), its period the DefaultExperiment's stepSize. The FMU carries the Python
code it runs in ``resources/``: a copy of the ``components`` package, and of the component's own
top-level package or module when it lives elsewhere, plus ``hector_export.json``
(:class:`components.sdk.fmi.block.ExportSpec`: parameters, world, seed, period). Packaging is
pythonfmu's (FMI 2.0) and pythonfmu3's (FMI 3.0): their binary embeds the importing host's
Python 3 (with numpy and what the component imports); the FMU bundles no interpreter.

What cannot be exported is refused with one line naming the port (:func:`export_problems`):
in FMI 2.0 an image port, or an array of more than :data:`FMI2_MAX_ELEMENTS` elements (FMI 3.0
has arrays: export with ``fmi=3``); an empty array; an int64 parameter outside FMI 2.0's 32-bit
Integer.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import tempfile
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from components.sdk.fmi.block import SPEC_FILE, ExportSpec, load_class
from components.sdk.problems import Problem, ProblemsError
from components.sdk.protocol import ComponentDescription, host_parameters

#: FMI versions ``export_fmu`` writes; the default is FMI 3.0, the current standard and the only
#: one with array variables (FMI 2.0 is there for the many tools that import only FMI 2.0)
FMI_VERSIONS = (2, 3)
DEFAULT_FMI = 3
#: at most this many scalar FMI 2.0 variables for one array port
FMI2_MAX_ELEMENTS = 1024
#: port dtypes that FMI 2.0's 32-bit Integer cannot hold
WIDE_INTEGERS = ("uint32", "int64", "uint64")
COMPONENTS = Path(__file__).resolve().parents[2]  # the components package
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.md")


def export_problems(description: ComponentDescription, fmi: int) -> list[tuple[str, str]]:
    """Why ``description`` cannot be an FMI ``fmi`` FMU: (what, how to fix it) per variable,
    each naming it; empty if it can."""
    problems = []
    for v in description.variables:
        size = int(np.prod(v.shape)) if v.shape else 1
        what = f"{v.causality.value} {v.name!r} ({v.type_signature()})"
        if v.shape and size == 0:
            problems.append((f"{what} is an empty array", "give it at least one element"))
        elif fmi == 2 and v.kind == "image":
            problems.append(
                (
                    f"{what} is an image: FMI 2.0 has no array variables",
                    "export it as FMI 3.0 (--fmi 3)",
                )
            )
        elif fmi == 2 and size > FMI2_MAX_ELEMENTS:
            problems.append(
                (
                    f"{what} would be {size} FMI 2.0 scalars (at most {FMI2_MAX_ELEMENTS})",
                    "export it as FMI 3.0 (--fmi 3)",
                )
            )
        elif fmi == 2 and v.causality.value != "parameter" and v.dtype in WIDE_INTEGERS:
            problems.append(
                (f"{what} does not fit FMI 2.0's 32-bit Integer", "export it as FMI 3.0")
            )
        elif fmi == 2 and v.dtype == "int64" and v.start is not None:
            start = np.asarray(v.start)
            if start.size and (start.min() < -(2**31) or start.max() >= 2**31):
                problems.append(
                    (f"{what} does not fit FMI 2.0's 32-bit Integer", "export it as FMI 3.0")
                )
    return problems


def model_identifier(name: str) -> str:
    """The FMU's model identifier (a C identifier) from a component's name: ``vision`` ->
    ``Vision``, ``my-block 2`` -> ``MyBlock2``."""
    words = re.split(r"[^0-9A-Za-z]+", name)
    identifier = "".join(w[:1].upper() + w[1:] for w in words if w)
    if not identifier or identifier[0].isdigit():
        identifier = f"Block{identifier}"
    return identifier


def _source_roots(class_spec: str) -> list[Path]:
    """The packages (or single modules) an FMU of ``class_spec`` carries: ``components`` and
    the top-level package of the class's module."""
    roots = [COMPONENTS]
    top = class_spec.partition(":")[0].split(".")[0]
    if top != "components":
        spec = importlib.util.find_spec(top)
        if spec is None or spec.origin is None and not spec.submodule_search_locations:
            raise ValueError(f"cannot find the module {top!r} to package")
        if spec.submodule_search_locations:
            roots.append(Path(list(spec.submodule_search_locations)[0]))
        else:
            roots.append(Path(spec.origin))
    return roots


def export_fmu(
    class_spec: str,
    out: str | Path,
    fmi: int = DEFAULT_FMI,
    parameters: Mapping[str, Any] | None = None,
    world: Mapping[str, Any] | None = None,
    seed: int = 0,
    period_ns: int | None = None,
    name: str | None = None,
) -> Path:
    """Build the component ``class_spec`` (``module:Class``) as an FMI ``fmi`` co-simulation FMU
    at ``out`` (a ``.fmu`` file name, or a folder: then ``<folder>/<name>.fmu``) and return
    its path. ``parameters`` (as a scenario gives them) become the parameters' start values;
    ``world`` (a :meth:`components.world.World.to_dict`) and ``seed`` are what ``setup`` gets;
    ``period_ns`` defaults to the description's. Raises :class:`ProblemsError`, one line per
    problem, for what cannot be exported."""
    where = class_spec
    if fmi not in FMI_VERSIONS:
        raise ProblemsError([Problem("--fmi", f"FMI {fmi} is not written", "use 2 or 3", where)])
    try:
        component_class = load_class(class_spec)
        description, _ = host_parameters(component_class, parameters)
    except (ImportError, AttributeError, ValueError) as error:
        raise ProblemsError(
            [
                Problem(
                    "component",
                    str(error).replace("\n", " "),
                    "check the class and --set (a module of this folder needs PYTHONPATH=.)",
                    where,
                )
            ]
        ) from None
    found = export_problems(description, fmi)
    if found:
        raise ProblemsError([Problem("port", what, fix, where) for what, fix in found])
    identifier = model_identifier(name or description.name)
    spec = ExportSpec(
        class_spec=class_spec,
        parameters=dict(parameters or {}),
        world=dict(world) if world is not None else None,
        seed=int(seed),
        period_ns=int(period_ns or description.period_ns),
        fmi=fmi,
    )
    out = Path(out)
    destination = out if out.suffix == ".fmu" else out / f"{(name or description.name)}.fmu"
    destination.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hector_fmu_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        project_files = []
        for root in _source_roots(class_spec):
            target = stage / root.name
            if root.is_dir():
                shutil.copytree(root, target, ignore=_IGNORE)
            else:
                shutil.copy2(root, target)
            project_files.append(target)
        (stage / SPEC_FILE).write_text(spec.to_json())
        project_files.append(stage / SPEC_FILE)
        # the slave module's name is unique per export: pythonfmu(3) imports it by name, and
        # a second FMU with the same module name in one process would get the first's class
        script = stage / f"{identifier.lower()}_fmi{fmi}_{uuid.uuid4().hex[:12]}.py"
        script.write_text(_script(identifier, fmi, description))
        built = Path(tmp) / "built"
        built.mkdir()
        if fmi == 2:
            from pythonfmu.builder import FmuBuilder
        else:
            from pythonfmu3.builder import FmuBuilder
        made = FmuBuilder.build_FMU(
            script,
            dest=built,
            project_files=project_files,
            needsExecutionTool="true",
            canHandleVariableCommunicationStepSize="true",
        )
        shutil.move(str(made), destination)
    return destination


def _script(identifier: str, fmi: int, description: ComponentDescription) -> str:
    """The slave script pythonfmu(3) packages: one class named after the model."""
    base, module, library = (
        ("ComponentSlave2", "slave2", "pythonfmu import Fmi2Slave")
        if fmi == 2
        else ("ComponentSlave3", "slave3", "pythonfmu3 import Fmi3Slave")
    )
    slave = "Fmi2Slave" if fmi == 2 else "Fmi3Slave"
    return (
        f'"""FMI {fmi}.0 slave of the component {description.name!r} (hector-cosim export)."""\n\n'
        f"from {library}\n\n"
        f"from components.sdk.fmi.{module} import {base}\n\n\n"
        f"class {identifier}({base}, {slave}):\n"
        f'    """{description.name}: see components.sdk.fmi.{module}."""\n'
    )
