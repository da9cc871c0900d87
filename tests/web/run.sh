#!/usr/bin/env bash
# Browser test of the operator console against the real server binary.
#   tests/web/run.sh [MATBENCH_BIN]     (default: $MATBENCH_BIN or build/server/matbench)
# Needs node, /usr/bin/chromium and web/node_modules (cd web && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
exec node "$here/console.test.mjs" "$@"
