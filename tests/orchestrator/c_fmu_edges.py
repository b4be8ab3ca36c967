"""An FMI 3.0 co-simulation FMU written in C for the FMU slot's edges: direct feedthrough,
every integer width, an Enumeration, declared ranges.

``Edges``: parameter ``k`` Float64 (start 0.5, min 0, max 1); input ``u`` Float64 (start 0,
min -10, max 10) and output ``y = k u``, declared as depending on ``u`` (direct feedthrough,
as the Reference FMU Feedthrough); inputs ``i8`` Int8, ``i16`` Int16, ``u32`` UInt32, ``i64``
Int64, ``u64`` UInt64, ``mode`` Enumeration (1, 2, 3) and the outputs ``o_i8 = i8``,
``o_i16 = i16``, ``o_u32 = u32 + 1``, ``o_i64 = i64 - 1``, ``o_u64 = u64``, ``o_mode = mode``
(each depending on its input); output ``n`` Int64, the steps made (no dependency). Outputs are
computed from the values set whenever they are read. :data:`BINARY_VARIABLE` is a Binary
output that a variant of the model description adds (no port can carry it).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from tests.orchestrator.c_fmu import build_c_fmu

TOKEN = "{7c1e0f3a-5b2d-4e8f-a1c9-3d6b8e2f4a10}"
IMPLEMENTED = {
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateCoSimulation",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3Terminate",
    "fmi3DoStep",
    *(
        f"fmi3{op}{t}"
        for op in ("Get", "Set")
        for t in ("Float64", "Int8", "Int16", "UInt32", "Int64", "UInt64")
    ),
}

_ACCESSORS = "".join(
    f"""
fmi3Status fmi3Get{t}(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3{t} v[],
                      size_t nv) {{
    Model *m = i;
    compute(m);
    for (size_t k = 0; k < n; k++) {{
        if (vr[k] >= NVR) return fmi3Error;
        v[k] = (fmi3{t})m->{store}[vr[k]];
    }}
    return fmi3OK;
}}
fmi3Status fmi3Set{t}(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                      const fmi3{t} v[], size_t nv) {{
    Model *m = i;
    for (size_t k = 0; k < n; k++) {{
        if (vr[k] >= NVR) return fmi3Error;
        m->{store}[vr[k]] = v[k];
    }}
    return fmi3OK;
}}
"""
    for t, store in (
        ("Float64", "f"),
        ("Int8", "s"),
        ("Int16", "s"),
        ("UInt32", "u"),
        ("Int64", "s"),
        ("UInt64", "u"),
    )
)

SOURCE = (
    r"""
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

#define NVR 20
typedef struct {
    double f[NVR];
    long long s[NVR];
    unsigned long long u[NVR];
} Model;

static void compute(Model *m) {
    m->f[3] = m->f[1] * m->f[2];
    m->s[14] = m->s[4];
    m->s[16] = m->s[5];
    m->u[10] = m->u[6] + 1;
    m->s[11] = m->s[7] - 1;
    m->u[12] = m->u[8];
    m->s[13] = m->s[9];
}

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
    m->f[1] = 0.5;
    m->s[9] = 1;
    return m;
}
void fmi3FreeInstance(fmi3Instance i) { free(i); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean td, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean sd, fmi3Float64 stop) {
    ((Model *)i)->f[0] = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance i) { return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last) {
    Model *m = i;
    *event = fmi3False; *early = fmi3False; *terminate = fmi3False;
    m->f[0] = t + h;
    m->s[15] += 1;
    *last = m->f[0];
    return fmi3OK;
}
""".replace("TOKEN", TOKEN)
    + _ACCESSORS
)

#: (type, name, value reference, causality, extra attributes)
VARIABLES = (
    ("Float64", "k", 1, "parameter", 'variability="fixed" start="0.5" min="0" max="1"'),
    ("Float64", "u", 2, "input", 'start="0" min="-10" max="10"'),
    ("Float64", "y", 3, "output", ""),
    ("Int8", "i8", 4, "input", 'start="0"'),
    ("Int16", "i16", 5, "input", 'start="0"'),
    ("UInt32", "u32", 6, "input", 'start="0"'),
    ("Int64", "i64", 7, "input", 'start="0"'),
    ("UInt64", "u64", 8, "input", 'start="0"'),
    ("Enumeration", "mode", 9, "input", 'declaredType="Mode" start="1"'),
    ("UInt32", "o_u32", 10, "output", ""),
    ("Int64", "o_i64", 11, "output", ""),
    ("UInt64", "o_u64", 12, "output", ""),
    ("Enumeration", "o_mode", 13, "output", 'declaredType="Mode"'),
    ("Int8", "o_i8", 14, "output", ""),
    ("Int64", "n", 15, "output", ""),
    ("Int16", "o_i16", 16, "output", ""),
)
#: output -> the input it depends on (ModelStructure dependencies); None: on none
DEPENDS = {
    "y": 2,
    "o_u32": 6,
    "o_i64": 7,
    "o_u64": 8,
    "o_mode": 9,
    "o_i8": 4,
    "n": None,
    "o_i16": 5,
}
BINARY_VARIABLE = '    <Binary name="blob" valueReference="17" causality="output"/>\n'


def model_description(extra: str = "") -> str:
    """The model description, with ``extra`` variables added at the end."""
    lines = []
    for fmi_type, name, reference, causality, attributes in VARIABLES:
        variability = "" if "variability" in attributes else ' variability="discrete"'
        if fmi_type == "Float64" and causality != "parameter":
            variability = ' variability="continuous"'
        lines.append(
            f'    <{fmi_type} name="{name}" valueReference="{reference}" causality="{causality}"'
            f"{variability} {attributes}/>\n"
        )
    structure = "".join(
        f'    <Output valueReference="{reference}" dependencies="{DEPENDS[name] or ""}"/>\n'
        for _, name, reference, causality, _ in VARIABLES
        if causality == "output"
    )
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Edges" instantiationToken="{TOKEN}"
    description="feedthrough, integer widths, an enumeration, declared ranges">
  <CoSimulation modelIdentifier="Edges" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions>
    <EnumerationType name="Mode">
      <Item name="slow" value="1"/>
      <Item name="medium" value="2"/>
      <Item name="fast" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
{"".join(lines)}{extra}  </ModelVariables>
  <ModelStructure>
{structure}  </ModelStructure>
</fmiModelDescription>
"""


def build_edges(folder: Path) -> Path:
    """Compile Edges for x86_64-linux and package it as ``folder/Edges.fmu``."""
    return build_c_fmu(folder, "Edges", SOURCE, model_description(), IMPLEMENTED)


def variant(fmu: Path, target: Path, xml: str | None = None, binary: bytes | None = None) -> Path:
    """A copy of ``fmu`` at ``target`` with another model description or binary."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as out:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "modelDescription.xml" and xml is not None:
                data = xml.encode()
            elif item.filename.startswith("binaries/") and binary is not None:
                data = binary
            out.writestr(item.filename, data)
    return target
