"""Export the Walknet controller as a real FMI 2.0 co-simulation FMU (pythonfmu).

``export_fmu(out)`` packages :mod:`components.walknet.fmu_slave` (an ``Fmi2Slave`` wrapping
:class:`components.walknet.component.Walknet`) together with a copy of exactly the modules it
imports (``components.protocol``, ``components.walknet``, ``components.robot.model``
and the robot description ``hector.urdf``) into the FMU's ``resources/`` folder. The FMU runs in
any host that can load pythonfmu's binary and whose Python has numpy (pythonfmu's requirement:
the FMU embeds the host's libpython, it does not bundle an interpreter).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from pythonfmu.builder import FmuBuilder

HERE = Path(__file__).resolve().parent
COMPONENTS = HERE.parent

#: Files of the ``components`` package the FMU needs, relative to ``components/``.
PACKAGED_FILES: tuple[str, ...] = (
    "__init__.py",
    "protocol.py",
    "robot/__init__.py",
    "robot/model.py",
    "robot/hector.urdf",
    "walknet/__init__.py",
    "walknet/component.py",
    "walknet/controller.py",
    "walknet/kinematics.py",
)

SLAVE_SCRIPT = HERE / "fmu_slave.py"
MODEL_IDENTIFIER = "WalknetFMU"


def export_fmu(out: str | Path) -> Path:
    """Build ``walknet`` as an FMU at ``out`` and return its path.

    ``out`` is either a file name ending in ``.fmu`` or a directory (then the FMU is
    ``<out>/walknet.fmu``). Parent directories are created.
    """
    out = Path(out)
    if out.suffix == ".fmu":
        destination = out
    else:
        destination = out / "walknet.fmu"
    destination.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="walknet_fmu_") as tmp:
        stage = Path(tmp) / "components"
        for relative in PACKAGED_FILES:
            target = stage / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(COMPONENTS / relative, target)
        built = FmuBuilder.build_FMU(
            SLAVE_SCRIPT,
            dest=destination,
            project_files=[stage],
            needsExecutionTool="true",
            canHandleVariableCommunicationStepSize="true",
        )
    return Path(built)
