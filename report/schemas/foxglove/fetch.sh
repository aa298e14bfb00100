#!/usr/bin/env bash
# Writes the JSON schemas of the Foxglove message types the recording uses, as Foxglove
# publishes them in the npm package @foxglove/schemas (generated from foxglove-sdk), one file
# per type. The recording's channels carry these files as they are; CI (tests/foxglove/)
# checks every message against them and them against the package.
# Usage: report/schemas/foxglove/fetch.sh [VERSION [DIR]] (DIR: this directory by default;
# CI writes the published ones elsewhere and compares).
set -euo pipefail
version="${1:-2.1.0}"
here="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "${2:-$here}"
here="$(cd "${2:-$here}" && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "@foxglove/schemas@$version" >/dev/null && tar xzf ./*.tgz)
for t in FrameTransforms SceneUpdate LaserScan Grid; do
    node -e "const s = require('$tmp/package/dist/jsonschema/index.js');
             process.stdout.write(JSON.stringify(s['$t'], null, 2) + '\n');" > "$here/$t.json"
done
echo "$version" > "$here/VERSION"
