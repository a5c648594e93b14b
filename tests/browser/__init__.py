"""Browser tests of the editor (Playwright + Debian Chromium)."""
