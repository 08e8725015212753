#!/usr/bin/env bash
# The README's pictures: the default patch's final image and its step-by-step sheet.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mre render patches/mre.yaml --size 1280x720 -o docs/mre.png --dump "$tmp" -q
cp "$tmp/steps.png" docs/steps.png
