"""How a run is executed: the lockstep loop both executions share (:mod:`lockstep`), the bus
execution with every block its own process (:mod:`bus`: the control plane :mod:`control`, the
processes :mod:`supervisor`), the same schedule in one process (:mod:`in_process`), the
samples each input is given (:mod:`history`) and what ends a run early (:mod:`faults`)."""
