"""A small script the editor injects into each browser page, for two seams of viser 1.1's client.

1. viser's keyboard camera controls listen on ``document`` and skip only form
   elements (input, textarea, select), but its slider handles are
   ``div[role=slider]``: arrow keys on a focused M_i slider changed M_i *and* turned
   the camera. The script stops camera keys that start on a focused widget
   (slider, dropdown, option, button) at ``document.body``, after React (whose
   listener sits on the app's root element, below body) has handled them, before
   they bubble to the camera's listener on ``document``.
2. viser's upload button shows its own green "File uploaded successfully." once
   the bytes have arrived, before the server has read them; beside the editor's
   red "Import refused" it says the opposite. The script hides that notice; the
   editor itself says "Imported ..." or "Import refused".

viser renders ``add_html`` content with ``innerHTML``, which does not run
``<script>`` tags, so the script rides on an image's ``onerror`` (an empty data
URL always fails to decode). It installs itself once per page.
"""

from __future__ import annotations

import html

import viser

CAMERA_KEYS = ("KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE")
"""viser's camera keys besides the arrows (``event.code``)."""

_SCRIPT = """
if (!window.__cdvizPatched) {
  window.__cdvizPatched = true;
  const widget = '[role=slider],[role=combobox],[role=listbox],[role=option],button';
  const camera = new Set(['ArrowUp','ArrowDown','ArrowLeft','ArrowRight',%(keys)s]);
  const stop = (e) => {
    if (camera.has(e.code) && e.target instanceof Element && e.target.closest(widget)) {
      e.stopPropagation();
    }
  };
  document.body.addEventListener('keydown', stop);
  document.body.addEventListener('keyup', stop);
  const hideUploadNotice = () => {
    for (const n of document.querySelectorAll('.mantine-Notification-root')) {
      if (n.style.display !== 'none' && n.textContent.includes('File uploaded successfully')) {
        n.style.display = 'none';
      }
    }
  };
  new MutationObserver(hideUploadNotice).observe(
    document.body, {childList: true, subtree: true, characterData: true});
}
"""


def patch_script() -> str:
    """The JavaScript source the page runs."""
    return _SCRIPT % {"keys": ",".join(f"'{k}'" for k in CAMERA_KEYS)}


def install(server: viser.ViserServer) -> viser.GuiHtmlHandle:
    """Add the script to the GUI (every client, present and future, runs it once)."""
    attribute = html.escape(" ".join(patch_script().split()), quote=True)
    return server.gui.add_html(
        f'<img alt="" src="data:," style="display:none" onerror="{attribute}">', order=-1e9
    )


__all__ = ["CAMERA_KEYS", "install", "patch_script"]
