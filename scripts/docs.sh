#!/usr/bin/env bash
# Build the documentation site (Sphinx: the Markdown pages of docs/ through MyST, the API reference
# by autodoc) into docs/_build/html, with every warning an error. OUT: another output folder.
set -euo pipefail
EXTRAS="${EXTRAS:-docs}"
source "$(dirname "$0")/_venv.sh"
"$PY" -m sphinx -W --keep-going -q -b html docs "${OUT:-docs/_build/html}"
echo "docs: built ${OUT:-docs/_build/html}/site.html"
