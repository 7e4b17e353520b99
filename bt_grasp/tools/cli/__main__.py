"""``python -m bt_grasp.tools.cli``: the ``bt-grasp`` command."""

import sys

from bt_grasp.tools.cli import main

sys.exit(main())
