"""``python -m cdviz``: the same as the ``cdviz`` command."""

from __future__ import annotations

import sys

from cdviz.cli import main

sys.exit(main())
