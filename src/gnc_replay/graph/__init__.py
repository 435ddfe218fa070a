"""The composed graph: player → EKF → reacquisition → ΔV, in one process or one each.

:mod:`~gnc_replay.graph.registry` names the nodes, :mod:`~gnc_replay.graph.settings` gives
them the run's parameters, :mod:`~gnc_replay.graph.in_process` and
:mod:`~gnc_replay.graph.processes` replay one unit (a bag, or the merged bags) each in its
own way and return one :class:`~gnc_replay.graph.outcome.ReplayOutcome`, and
:mod:`~gnc_replay.graph.run` is ``gnc-replay run``: bags in, products and summary out.
The graph reads nodes only through :class:`gnc_replay.nodes.protocol.GraphNode`.
"""
