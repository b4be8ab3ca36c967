"""Any block hosted inside an FMI co-simulation FMU: :func:`export.export_fmu` builds the FMU
from the block's description (FMI 3.0 by default, 2.0 on request); :mod:`slave2` and
:mod:`slave3` are the FMU's side (pythonfmu, pythonfmu3), over :mod:`block`'s shared set-up and
step. The other way round, an FMU in a scenario's slot, is the ``fmu`` block
(:mod:`components.fmu`)."""
