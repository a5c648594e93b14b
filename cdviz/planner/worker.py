"""Entry point of the planner's search process: ``python -m cdviz.planner.worker``."""

from __future__ import annotations

from cdviz.planner.pool import serve

if __name__ == "__main__":
    serve()
