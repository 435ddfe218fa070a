"""``python -m gnc_replay.nodes.player BAG ...`` (same as ``gnc-replay play``)."""

from __future__ import annotations

import sys

from gnc_replay.nodes.player.verb import main

if __name__ == "__main__":
    sys.exit(main())
