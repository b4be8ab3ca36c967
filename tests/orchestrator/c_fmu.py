"""A small FMI 3.0 co-simulation FMU written in C and built here with gcc: an FMU not made by
this project's packagers, with the native FMI 3.0 types a camera block needs.

``ImageStats``: input ``image`` UInt16[4][6]; parameters ``scale`` Float32 (0.5) and ``t_end``
Float64 (1e9 s); outputs ``total`` Float64 = scale x the sum of the pixels, ``row_means``
Float32[4] (each row's mean), ``peak`` UInt16 (the largest pixel), all of the inputs at the
step's start, reported after it. A step that starts at or after ``t_end`` is discarded with
``terminateSimulation`` (as the Reference FMU Stair ends its simulation), logging why.

The C file implements what a co-simulation needs; the other FMI 3.0 functions (fmpy loads all
of them) are stubs that answer fmi3Error.
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy

HEADERS = Path(fmpy.__file__).parent / "c-code"
IMPLEMENTED = {
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateCoSimulation",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3Terminate",
    "fmi3GetFloat64",
    "fmi3SetFloat64",
    "fmi3GetFloat32",
    "fmi3SetFloat32",
    "fmi3GetUInt16",
    "fmi3SetUInt16",
    "fmi3DoStep",
}
TOKEN = "{5a2a3c7e-1d0b-4f6e-9c1a-2b7d9e4f0a11}"

SOURCE = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

typedef struct {
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
    double time, t_end, total;
    float scale, row_means[4];
    unsigned short image[24], peak;
} Model;

enum { VR_TIME = 0, VR_SCALE = 1, VR_T_END = 2, VR_IMAGE = 3, VR_TOTAL = 4, VR_ROWS = 5,
       VR_PEAK = 6 };

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String c[]) {
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean event, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    if (strcmp(token, "TOKEN") != 0) return NULL;
    Model *m = calloc(1, sizeof(Model));
    m->log = log; m->env = env; m->scale = 0.5f; m->t_end = 1e9;
    return m;
}
void fmi3FreeInstance(fmi3Instance i) { free(i); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean td, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean sd, fmi3Float64 stop) {
    ((Model *)i)->time = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance i) { return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 v[], size_t nv) {
    Model *m = i;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == VR_TIME) v[k] = m->time;
        else if (vr[k] == VR_T_END) v[k] = m->t_end;
        else if (vr[k] == VR_TOTAL) v[k] = m->total;
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nv) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == VR_T_END) ((Model *)i)->t_end = v[k];
        else return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3GetFloat32(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                          fmi3Float32 v[], size_t nv) {
    Model *m = i;
    size_t at = 0;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == VR_SCALE) v[at++] = m->scale;
        else if (vr[k] == VR_ROWS) for (int r = 0; r < 4; r++) v[at++] = m->row_means[r];
        else return fmi3Error;
    }
    return at == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetFloat32(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float32 v[], size_t nv) {
    if (n != 1 || vr[0] != VR_SCALE) return fmi3Error;
    ((Model *)i)->scale = v[0];
    return fmi3OK;
}
fmi3Status fmi3GetUInt16(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                         fmi3UInt16 v[], size_t nv) {
    Model *m = i;
    size_t at = 0;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == VR_IMAGE) for (int p = 0; p < 24; p++) v[at++] = m->image[p];
        else if (vr[k] == VR_PEAK) v[at++] = m->peak;
        else return fmi3Error;
    }
    return at == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetUInt16(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                         const fmi3UInt16 v[], size_t nv) {
    if (n != 1 || vr[0] != VR_IMAGE || nv != 24) return fmi3Error;
    memcpy(((Model *)i)->image, v, sizeof(((Model *)i)->image));
    return fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last) {
    Model *m = i;
    *event = fmi3False; *early = fmi3False; *terminate = fmi3False; *last = t;
    if (t >= m->t_end - 1e-12) {
        char text[80];
        snprintf(text, sizeof text, "ImageStats reached t_end = %g s", m->t_end);
        if (m->log) m->log(m->env, fmi3Discard, "logStatusDiscard", text);
        *terminate = fmi3True;
        return fmi3Discard;
    }
    double sum = 0;
    m->peak = 0;
    for (int r = 0; r < 4; r++) {
        double row = 0;
        for (int c = 0; c < 6; c++) {
            unsigned short p = m->image[r * 6 + c];
            row += p;
            if (p > m->peak) m->peak = p;
        }
        m->row_means[r] = (float)(row / 6.0);
        sum += row;
    }
    m->total = m->scale * sum;
    m->time = t + h;
    *last = m->time;
    return fmi3OK;
}
""".replace("TOKEN", TOKEN)

MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="ImageStats" instantiationToken="{TOKEN}"
    description="pixel statistics of a 4 x 6 UInt16 image">
  <CoSimulation modelIdentifier="ImageStats" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float32 name="scale" valueReference="1" causality="parameter" variability="fixed"
        start="0.5"/>
    <Float64 name="t_end" valueReference="2" causality="parameter" variability="fixed"
        start="1e9" unit="s"/>
    <UInt16 name="image" valueReference="3" causality="input" variability="discrete" start="0">
      <Dimension start="4"/>
      <Dimension start="6"/>
    </UInt16>
    <Float64 name="total" valueReference="4" causality="output" variability="discrete"/>
    <Float32 name="row_means" valueReference="5" causality="output" variability="discrete">
      <Dimension start="4"/>
    </Float32>
    <UInt16 name="peak" valueReference="6" causality="output" variability="discrete"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4"/>
    <Output valueReference="5"/>
    <Output valueReference="6"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="5"/>
    <InitialUnknown valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
"""


def stubs(implemented=IMPLEMENTED, version: int = 3) -> str:
    """Every other FMI ``version`` (2 or 3) function, answering Error (its arguments are not
    read): fmpy loads all of them."""
    names = re.findall(
        rf"^#define (fmi{version}\w+)\s+fmi{version}FullName",
        (HEADERS / f"fmi{version}Functions.h").read_text(),
        re.M,
    )
    return "".join(f"int {n}(void) {{ return 3; }}\n" for n in names if n not in implemented)


def build_c_fmu(
    folder: Path,
    identifier: str,
    source: str,
    model_description: str,
    implemented,
    version: int = 3,
) -> Path:
    """Compile ``source`` (with stubs for the FMI ``version`` functions not ``implemented``)
    for x86_64 Linux and package it with ``model_description`` as ``folder/<identifier>.fmu``
    (the binary in FMI 3.0's ``binaries/x86_64-linux``, FMI 2.0's ``binaries/linux64``)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model.c").write_text(source)
    (folder / "stubs.c").write_text(stubs(implemented, version))
    library = folder / f"{identifier}.so"
    subprocess.run(
        [
            "gcc",
            "-shared",
            "-fPIC",
            "-O1",
            f"-I{HEADERS}",
            "-o",
            str(library),
            str(folder / "model.c"),
            str(folder / "stubs.c"),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    path = folder / f"{identifier}.fmu"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", model_description)
        platform = "x86_64-linux" if version == 3 else "linux64"
        archive.write(library, f"binaries/{platform}/{identifier}.so")
        archive.writestr("sources/model.c", source)
    return path


def build_image_stats(folder: Path) -> Path:
    """Compile ImageStats for x86_64-linux and package it as ``folder/ImageStats.fmu``."""
    return build_c_fmu(folder, "ImageStats", SOURCE, MODEL_DESCRIPTION, IMPLEMENTED)
