#!/usr/bin/env bash
# Installs the browser pages' npm packages (three.js) into web/node_modules,
# exactly as web/package-lock.json pins them. Skipped when already installed.
set -euo pipefail
cd "$(dirname "$0")/../web"
if [ ! -f node_modules/three/build/three.module.js ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  echo "web-setup: npm ci (three.js)"
  npm ci --no-audit --no-fund --loglevel=error
fi
