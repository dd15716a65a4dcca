#!/usr/bin/env bash
# Debian's Chromium for the viewer's browser test (tests/test_viewer.py drives it with
# Playwright, which is pip-installed with the test extra; `playwright install` is never run:
# it would download a browser of its own). Installs only when /usr/bin/chromium is missing
# and we are root with apt-get; never fails the setup: without a browser that test skips.
set -uo pipefail
if [ -x /usr/bin/chromium ]; then
    exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "note: no /usr/bin/chromium; the browser test will skip (as root: apt-get install chromium)" >&2
    exit 0
fi
echo "installing Debian's chromium for the browser test ..." >&2
if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
    >/tmp/springmesh-apt-chromium.log 2>&1; then
    echo "note: apt-get could not install chromium (see /tmp/springmesh-apt-chromium.log);" \
        "the browser test will skip" >&2
fi
exit 0
