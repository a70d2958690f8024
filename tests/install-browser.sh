#!/bin/sh
# The browser of the viewer's end-to-end test (tests/test_viewer_e2e.py): Debian's
# chromium, which Playwright drives as the system browser (no browser download).
set -e
if command -v chromium >/dev/null 2>&1; then
    exit 0
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    exit 0
fi
echo "install Chromium for the viewer's browser test (Debian: sudo apt-get install chromium)" >&2
exit 1
