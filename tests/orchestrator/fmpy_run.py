"""``fmpy.simulate_fmu`` in a fresh interpreter, for FMUs made with pythonfmu / pythonfmu3.

Their binary runs Python in the process that loads it; ``simulate_fmu`` unloads the library
when it is done, and Python objects the FMU made then outlive their code (a crash at a later
garbage collection). A subprocess keeps that away from the test session, and runs the FMU on
the copy of the code in its resources/ (the cwd is outside the repository).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

_RUN = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from fmpy import simulate_fmu

    fmu, options_file, input_file, out_file = sys.argv[1:5]
    options = json.load(open(options_file))
    if input_file != "-":
        options["input"] = np.load(input_file)
    np.save(out_file, simulate_fmu(fmu, **options))
    """
)


def simulate(fmu: str | Path, input: np.ndarray | None = None, **options) -> np.ndarray:
    """``fmpy.simulate_fmu(fmu, input=input, **options)`` run in a subprocess; its result."""
    with tempfile.TemporaryDirectory(prefix="fmpy_run_") as tmp:
        folder = Path(tmp)
        (folder / "options.json").write_text(json.dumps(options))
        input_file = "-"
        if input is not None:
            input_file = str(folder / "input.npy")
            np.save(input_file, input)
        out = folder / "result.npy"
        done = subprocess.run(
            [
                sys.executable,
                "-c",
                _RUN,
                str(fmu),
                str(folder / "options.json"),
                input_file,
                str(out),
            ],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr[-3000:]
        return np.load(out)
