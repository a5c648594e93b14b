"""``python -m cdviz.experiments``: see :mod:`cdviz.experiments.command`."""

from __future__ import annotations

from cdviz.experiments.command import main

if __name__ == "__main__":
    raise SystemExit(main())
