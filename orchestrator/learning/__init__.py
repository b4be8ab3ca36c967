"""Learning against the co-simulation: the Gymnasium environment and its parts.

* :mod:`~orchestrator.learning.env`: :class:`HectorEnv`, the ``gymnasium.Env`` (spaces,
  reward, termination, seeds);
* :mod:`~orchestrator.learning.wiring`: a scenario rewired with the agent in the steering law's
  place;
* :mod:`~orchestrator.learning.slot`: the agent's block and its hand-over to the environment;
* :mod:`~orchestrator.learning.episode`: one episode's in-process closed loop on its thread.
"""
