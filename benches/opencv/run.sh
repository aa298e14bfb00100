#!/bin/sh
# cv2.triangulatePoints on exactly the points of `cargo bench --bench vision`: builds the
# bench, has it print its points, and times OpenCV on them (PyPI opencv-python-headless).
set -eu
cd "$(dirname "$0")/../.."
python3 -c "import cv2" 2>/dev/null || pip install --quiet opencv-python-headless
cargo bench --no-run --bench vision 2>/dev/null
bin=$(ls -t target/release/deps/vision-* | grep -v '\.d$' | head -1)
points=${TMPDIR:-/tmp}/moca-vision-points.json
MOCA_DUMP_POINTS=1 "$bin" --bench --list 2>/dev/null | head -1 > "$points"
python3 benches/opencv/triangulate.py "$points"
