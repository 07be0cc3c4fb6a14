#!/usr/bin/env bash
# The browser UI's tests: unit tests of web/js's pure modules (node's test runner), then the
# end-to-end tests in Debian's chromium (playwright-core from tests/web/package-lock.json)
# against build/bin/agvd --sim. Screenshots land in tests/web/screenshots/.
# Usage: scripts/test-web.sh [--unit-only]   (AGVD=PATH picks another agvd; needs a build first)
set -euo pipefail
cd "$(dirname "$0")/.."
unit_only=0
for arg in "$@"; do
  case "$arg" in
    --unit-only) unit_only=1 ;;
    -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "test-web.sh: unknown argument '$arg'" >&2; exit 2 ;;
  esac
done
command -v node >/dev/null || { echo "test-web.sh: node is missing: run scripts/bootstrap.sh" >&2; exit 2; }
cd tests/web
# npm packages from the lock file, installed again only when the lock names another version.
want=$(node -p "require('./package-lock.json').packages['node_modules/playwright-core'].version")
have=$(node -p "try { require('./node_modules/playwright-core/package.json').version } catch { '' }")
if [[ $want != "$have" ]]; then
  npm ci --no-audit --no-fund --loglevel=error
fi
echo "== web UI: unit tests"
node --test unit/
((unit_only)) && exit 0
export AGVD=${AGVD:-$PWD/../../build/bin/agvd}
[[ -x $AGVD ]] || { echo "test-web.sh: $AGVD is missing: build first" >&2; exit 2; }
[[ -x ${CHROMIUM:-/usr/bin/chromium} ]] || { echo "test-web.sh: chromium is missing: run scripts/bootstrap.sh" >&2; exit 2; }
echo "== web UI: end to end in chromium"
node --test --test-concurrency=1 e2e/
