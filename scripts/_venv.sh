# Sourced by demo.sh and test.sh: make (or reuse) the virtual environment and install sb3-hacl.
#   VENV        where the environment lives (default: .venv in the repository)
#   PYTHON      the interpreter that creates it (default: python3)
#   TORCH_SPEC  the torch to install before the package (default: torch==2.13.0, a CPU build on
#               this project's machines; elsewhere pass e.g. TORCH_SPEC=torch for your own build)
#   EXTRAS      extras of sb3-hacl to install, e.g. "tests" or "tests,extra"; with "bench", the
#               benchmark package (benchmarks/) is installed too
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
VENV="${VENV:-.venv}"
PYTHON="${PYTHON:-python3}"
PY="$VENV/bin/python"
_install() {
    if [ ! -x "$VENV/bin/python" ]; then
        echo "Creating the virtual environment $VENV" >&2
        "$PYTHON" -m venv "$VENV"
    fi
    "$PY" -m pip install --quiet --upgrade pip
    # torch first: a plain 'torch' requirement would otherwise pull a multi-GB CUDA build.
    "$PY" -c "import torch" 2>/dev/null || "$PY" -m pip install --quiet "${TORCH_SPEC:-torch==2.13.0}"
    "$PY" -m pip install --quiet -e ".${EXTRAS:+[$EXTRAS]}"
    # the benchmark is a package of its own beside the library (benchmarks/, not in the wheel)
    case ",${EXTRAS:-}," in
        *,bench,*) "$PY" -m pip install --quiet --no-deps -e benchmarks ;;
    esac
}
# two scripts started side by side install one after the other (two pips on one environment
# break each other's files); flock is util-linux's, absent on e.g. macOS
if command -v flock >/dev/null 2>&1; then
    (flock 9; _install) 9>"$VENV.lock"
else
    _install
fi
