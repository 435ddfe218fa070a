"""The verbs of ``gnc-replay``, one module each (as ``ros2bag/verb/*.py``).

Each module has ``add_arguments(parser)`` and ``main(args) -> int``; :mod:`gnc_replay.cli`
imports only the verb asked for. A verb that starts rclpy imports it (and the modules that
import it) inside ``main``: loading rclpy takes ~0.3 s, which ``--help`` should not pay.
"""
