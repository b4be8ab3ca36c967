"""Is a file an FMI 2.0 or 3.0 co-simulation FMU that runs here? Checked at scenario validation, so a
bad FMU is a one-line problem naming what is wrong instead of an error deep inside fmpy.

In order: a readable zip archive, with a ``modelDescription.xml``, that parses as XML, is an
``fmiModelDescription`` of FMI 2.0 or 3.0, has a ``<CoSimulation>`` element, a binary for this
platform (``binaries/<platform>/<modelIdentifier>.<so|dll|dylib>``; the platform is fmpy's
``platform`` for FMI 2.0, e.g. ``linux64``, and its ``platform_tuple`` for FMI 3.0, e.g.
``x86_64-linux``), passes fmpy's schema validation of its version, has a usable
``DefaultExperiment stepSize`` (if any) and a binary that loads here as a shared library
exporting ``fmi2DoStep`` / ``fmi3DoStep`` (a file that is no library, or one built against a
library this host lacks, fails here rather than at the run).
"""

from __future__ import annotations

import math
import os
import zipfile
from functools import lru_cache
from xml.etree import ElementTree

from components.sdk.problems import check_duration, one_line


def check_fmu(path: str) -> tuple[str, str] | None:
    """None if ``path`` is a usable FMU, else ``(what is wrong, how to fix it)``, one line each."""
    try:
        stat = os.stat(path)
    except OSError as error:
        return f"cannot read the FMU: {error.strerror or error}", "check the path"
    return _check(path, stat.st_size, stat.st_mtime_ns)


@lru_cache(maxsize=32)
def _check(path: str, size: int, mtime_ns: int) -> tuple[str, str] | None:
    export = "export an FMI 2.0 or 3.0 co-simulation FMU for this platform"
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        return "not an FMU: not a zip archive", export
    except OSError as error:
        return f"cannot read the FMU: {error.strerror or error}", "check the file"
    with archive:
        names = set(archive.namelist())
        if "modelDescription.xml" not in names:
            return "not an FMU: the archive has no modelDescription.xml", export
        try:
            text = archive.read("modelDescription.xml")
        except (zipfile.BadZipFile, OSError, RuntimeError, ValueError) as error:
            return f"cannot read modelDescription.xml: {one_line(error)}", export
        try:
            root = ElementTree.fromstring(text)
        except ElementTree.ParseError as error:
            return f"modelDescription.xml is not well-formed XML: {one_line(error)}", export
        if root.tag != "fmiModelDescription":
            return (
                f"modelDescription.xml is not an FMI model description (root <{root.tag}>)",
                export,
            )
        version = root.get("fmiVersion")
        version = version or "(none)"
        if version != "2.0" and not version.startswith("3."):
            return f"is an FMI {version} FMU; only FMI 2.0 and 3.0 are supported", export
        cosimulation = root.find("CoSimulation")
        if cosimulation is None:
            kind = "model exchange only" if root.find("ModelExchange") is not None else "neither"
            return (
                f"is not a co-simulation FMU ({kind}: no <CoSimulation> element)",
                "export the FMU for co-simulation",
            )
        identifier = cosimulation.get("modelIdentifier") or ""
        from fmpy import platform as platform2
        from fmpy import platform_tuple, sharedLibraryExtension

        platform = platform_tuple if version.startswith("3") else platform2
        binary = f"binaries/{platform}/{identifier}{sharedLibraryExtension}"
        if binary not in names:
            present = sorted(
                {n.split("/")[1] for n in names if n.count("/") >= 2 and n.startswith("binaries/")}
            )
            return (
                f"has no binary for this platform ({platform}): no {binary} in the archive "
                f"(binaries for: {', '.join(present) or 'none'})",
                f"build the FMU for {platform}",
            )
        from fmpy import read_model_description

        try:
            model = read_model_description(path, validate=True)
        except Exception as error:  # fmpy's ValidationError, lxml's errors, ...
            found = [str(p) for p in getattr(error, "problems", None) or []]
            if found:
                more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
                reason = f"{one_line(found[0])}{more}"
            else:
                reason = one_line(error)
            return (
                f"modelDescription.xml does not follow the FMI {version} schema: {reason}",
                export,
            )
        experiment = model.defaultExperiment
        if experiment is not None and experiment.stepSize:
            try:
                step = float(experiment.stepSize)
            except ValueError:
                step = math.nan
            ns, message, _ = check_duration(step)
            if ns is None:
                return (
                    f"DefaultExperiment stepSize {experiment.stepSize}: {message}",
                    "fix the FMU's stepSize (its default period)",
                )
        problem = _load(archive, binary, "fmi3DoStep" if version.startswith("3") else "fmi2DoStep")
        if problem is not None:
            return f"its binary {binary} {problem}", f"build the FMU for {platform}"
    return None


def _load(archive: zipfile.ZipFile, binary: str, symbol: str) -> str | None:
    """Why ``binary`` of ``archive`` does not load as a shared library exporting ``symbol``
    (a copy in a temporary folder, loaded with ``ctypes``; its constructors run, as at the
    run), None if it does."""
    import ctypes
    import tempfile

    with tempfile.TemporaryDirectory(prefix="hector_fmu_check_") as folder:
        target = os.path.join(folder, os.path.basename(binary))
        with open(target, "wb") as file:
            file.write(archive.read(binary))
        try:
            library = ctypes.CDLL(target)
        except OSError as error:
            return f"does not load: {one_line(error).replace(target, os.path.basename(binary))}"
        if not hasattr(library, symbol):
            return f"does not export {symbol}"
    return None
