"""The framework a block is written against and hosted by.

- :mod:`~components.sdk.protocol`: the block contract (``Component``, ``ComponentDescription``,
  ``Variable``, ``Causality``, ``set_up``) and parameter resolution.
- :mod:`~components.sdk.problems`: one-line problems (file, field, message, fix) and field tables.
- :mod:`~components.sdk.samples`, :mod:`~components.sdk.wire`: timestamped samples and their
  protobuf wire encoding (the recording holds the same bytes).
- :mod:`~components.sdk.check`: a block checked against the contract.
- :mod:`~components.sdk.runner`, :mod:`~components.sdk.bus`, :mod:`~components.sdk.auth`: a block
  served on Zenoh in lockstep, the bus's sessions and the run's signed queries.
- :mod:`~components.sdk.free_running`, :mod:`~components.sdk.ros2`: a block on real robot I/O
  (the project's wire encoding or ROS 2 over rmw_zenoh).

It imports no block and no host (``orchestrator``); the layer contracts in pyproject.toml hold it
so.
"""
