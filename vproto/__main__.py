"""``python -m vproto``: the same as the ``vproto`` command."""

import sys

from vproto.cli import main

sys.exit(main())
