"""gnc_replay: replay recorded spacecraft GNC telemetry and reconstruct what the spacecraft did.

Attitude convention, everywhere: a quaternion q = (x, y, z, w), Hamilton, is the attitude
matrix R(q) with v_body = R(q) @ v_J2000 (the SPICE C-matrix; the conjugate of REP-103's
"orientation of body in world"). See :mod:`gnc_replay.core.frames`.
"""

from __future__ import annotations

__version__ = "0.1.0"
