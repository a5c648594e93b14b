#!/usr/bin/env bash
# Installs everything the test suite needs on a fresh Debian machine:
# cdviz with its test extra, and Debian's Chromium for the browser tests
# (Playwright cannot download its own browser here; the tests use /usr/bin/chromium).
set -euo pipefail
cd "$(dirname "$0")/.."

python -m pip install --quiet --disable-pip-version-check -e ".[test]"

if ! command -v chromium >/dev/null 2>&1; then
  SUDO=""
  if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi
chromium --version
