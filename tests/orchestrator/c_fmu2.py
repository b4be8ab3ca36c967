"""A small FMI 2.0 co-simulation FMU written in C and built here with gcc, for the FMI 2.0
feedthrough path: its ModelStructure names the inputs an output depends on by index.

``Gain2``: parameter ``k`` Real (start 0.5, min 0, max 1); input ``u`` Real (start 0); output
``y = k u``, declared as depending on ``u`` (``<Unknown index="3" dependencies="2"/>``: direct
feedthrough); output ``n`` Integer, the steps made (depending on no input). Outputs are
computed from the values set whenever they are read. :func:`model_description` without the
dependencies gives the FMI convention's FMU instead (an output without the attribute).
"""

from __future__ import annotations

from pathlib import Path

from tests.orchestrator.c_fmu import build_c_fmu

GUID = "{3f9d2b61-8c4e-4a7f-b1d5-6e0a2c9f8b34}"
IMPLEMENTED = {
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2SetReal",
    "fmi2GetInteger",
    "fmi2DoStep",
}

SOURCE = r"""
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_K = 1, VR_U = 2, VR_Y = 3, VR_N = 4 };
typedef struct { double real[4]; int steps; } Model;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation || strcmp(guid, "GUID") != 0) return NULL;
    Model *m = calloc(1, sizeof(Model));
    m->real[VR_K] = 0.5;
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined,
                               fmi2Real tolerance, fmi2Real start, fmi2Boolean stop_defined,
                               fmi2Real stop) {
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = c;
    memset(m, 0, sizeof(Model));
    m->real[VR_K] = 0.5;
    return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Model *m = c;
    m->real[VR_Y] = m->real[VR_K] * m->real[VR_U];
    for (size_t k = 0; k < n; k++) {
        if (vr[k] < VR_K || vr[k] > VR_Y) return fmi2Error;
        value[k] = m->real[vr[k]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Model *m = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] < VR_K || vr[k] > VR_U) return fmi2Error;
        m->real[vr[k]] = value[k];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_N) return fmi2Error;
        value[k] = ((Model *)c)->steps;
    }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    ((Model *)c)->steps += 1;
    return fmi2OK;
}
""".replace("GUID", GUID)


def model_description(dependencies: bool = True) -> str:
    """Gain2's model description; without ``dependencies`` its outputs carry no
    ``dependencies`` attribute (the FMI convention's FMU, no feedthrough)."""

    def depends(indices: str) -> str:
        return f' dependencies="{indices}"' if dependencies else ""

    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Gain2" guid="{GUID}"
    description="y = k u, a direct feedthrough" variableNamingConvention="flat"
    numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Gain2" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed"
        initial="exact"><Real start="0.5" min="0" max="1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous"
        initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="n" valueReference="4" causality="output" variability="discrete"
        initial="calculated"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"{depends("2")}/>
      <Unknown index="4"{depends("")}/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3"{depends("2")}/>
      <Unknown index="4"{depends("")}/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_gain2(folder: Path, dependencies: bool = True) -> Path:
    """Compile Gain2 for linux64 and package it as ``folder/Gain2.fmu``."""
    return build_c_fmu(
        folder, "Gain2", SOURCE, model_description(dependencies), IMPLEMENTED, version=2
    )
