#!/usr/bin/env bash
# The README's pictures: the default patch's final image and its step-by-step sheet, and the
# PBR example (patches/pbr.yaml over patches/material_study.glb).
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mre render patches/mre.yaml --size 1280x720 -o docs/mre.png --dump "$tmp" -q
cp "$tmp/steps.png" docs/steps.png
mre render patches/pbr.yaml --size 960x540 -o docs/pbr.png -q --png-level 9
