"""``python -m gnc_replay.nodes.dashboard``: run the node alone until Ctrl-C."""

import sys

from gnc_replay.nodes.dashboard.node import main

sys.exit(main())
