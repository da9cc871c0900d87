#!/usr/bin/env bash
# Browser test of the operator console against the real server binary.
#   tests/web/run.sh [MATBENCH_BIN]     (default: $MATBENCH_BIN or build/server/matbench)
# Needs node and /usr/bin/chromium; installs web/node_modules from the lockfile when missing
# (playwright-core never downloads a browser of its own here).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
web="$here/../../web"
if [[ ! -f "$web/node_modules/playwright-core/package.json" || ! -f "$web/node_modules/uplot/dist/uPlot.esm.js" ]]; then
  (cd "$web" && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)
fi
status=0
node "$here/console.test.mjs" "$@" || status=$?
node "$here/analysis.test.mjs" "$@" || status=$?   # run page, drive link, sweep page (issues 7, 11, 12)
exit $status
