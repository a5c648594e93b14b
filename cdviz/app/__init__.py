"""The cdviz browser editor (viser): edit a world in 3D, solve it, watch the plan.

The only package in cdviz that imports viser. ``cdviz serve`` calls :func:`serve`;
tests build an :class:`EditorApp` on their own server.
"""

from __future__ import annotations

from cdviz.app.app import MAX_UPLOAD_BYTES as MAX_UPLOAD_BYTES
from cdviz.app.app import EditorApp as EditorApp
from cdviz.app.serving import serve as serve
from cdviz.app.state import EditorState as EditorState

__all__ = ["MAX_UPLOAD_BYTES", "EditorApp", "EditorState", "serve"]
