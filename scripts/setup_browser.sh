#!/usr/bin/env bash
# Debian's Chromium for the viewer's browser test (placeholder; filled in with the viewer).
exit 0
