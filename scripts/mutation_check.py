"""
Sharpness check of the foundation tests: apply one deliberate bug at a time to the graph or the
curriculum, run their tests, and report which tests catch it. Every mutant must be caught.

    .venv/bin/python scripts/mutation_check.py

Sources are restored after each mutant, also on error.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTS = ["tests/test_graph.py", "tests/test_curriculum.py", "tests/test_delta.py"]

SINGLE_PASS = """        added, previous = 0, None
        for point in used:
            added += self._add_macros(point[None])[0]
            current = int(self._nearest(point[None], self._positions[: self._n])[0][0])
            if previous is not None and previous != current:
                self._adjacency[previous, current] = self._adjacency[current, previous] = True
            previous = current
"""

# name -> (file, exact text to replace, replacement)
MUTANTS = {
    "covered set misses the targets' neighbours": (
        "sb3_hacl/curriculum.py",
        "        covered[target] = True\n        covered |= adjacency[target]\n",
        "        covered[target] = True\n",
    ),
    "covered set misses an added macro-state's neighbours": (
        "sb3_hacl/curriculum.py",
        "        covered[index] = True\n        covered |= adjacency[index]\n",
        "        covered[index] = True\n",
    ),
    "covered set misses the added macro-state itself": (
        "sb3_hacl/curriculum.py",
        "        covered[index] = True\n        covered |= adjacency[index]\n",
        "        covered |= adjacency[index]\n",
    ),
    "expansion picks the largest uncovered index": (
        "sb3_hacl/curriculum.py",
        "index = int(uncovered[0])",
        "index = int(uncovered[-1])",
    ),
    "edges stored in one direction only": (
        "sb3_hacl/graph.py",
        "            self._adjacency[dst[moved], src[moved]] = True\n",
        "",
    ),
    "edges always start at the first position's macro-state (k never updated)": (
        "sb3_hacl/graph.py",
        "src, dst = indices[:-1], indices[1:]",
        "src, dst = np.full(len(indices) - 1, indices[0]), indices[1:]",
    ),
    "edges skip a step (s_i to s_i+2)": (
        "sb3_hacl/graph.py",
        "src, dst = indices[:-1], indices[1:]",
        "src, dst = indices[:-2], indices[2:]",
    ),
    "one pass: positions assigned while walking, before later macro-states exist": (
        "sb3_hacl/graph.py",
        "        added, nearest = self._add_macros(used)\n"
        "        if len(used) > 1:\n"
        "            indices = nearest  # without new macro-states, the first pass's nearest are the final ones\n"
        "            if indices is None or added:\n"
        "                indices = self._nearest(used, self._positions[: self._n])[0]\n"
        "            src, dst = indices[:-1], indices[1:]\n"
        "            moved = src != dst\n"
        "            self._adjacency[src[moved], dst[moved]] = True\n"
        "            self._adjacency[dst[moved], src[moved]] = True\n",
        SINGLE_PASS,
    ),
    "edge pass reuses the first pass's nearest macro-states after adding new ones": (
        "sb3_hacl/graph.py",
        "            if indices is None or added:\n",
        "            if indices is None:\n",
    ),
    "new macro-state at distance >= delta instead of > delta": (
        "sb3_hacl/graph.py",
        "candidates = points[dist > self.delta]",
        "candidates = points[dist >= self.delta]",
    ),
    "clip length ignored by the edge pass": (
        "sb3_hacl/graph.py",
        "            if indices is None or added:\n",
        "            used = points\n            if True:\n",
    ),
}


def main() -> int:
    missed = 0
    for name, (relative, old, new) in MUTANTS.items():
        path = ROOT / relative
        original = path.read_text()
        if old not in original:
            print(f"STALE  {name}: the text to mutate is no longer in {relative}")
            missed += 1
            continue
        path.write_text(original.replace(old, new, 1))
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *TESTS],
                cwd=ROOT,
                capture_output=True,
                text=True,
                env={**os.environ, "HYPOTHESIS_PROFILE": "ci"},
            )
        finally:
            path.write_text(original)
        caught = [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("FAILED")]
        if proc.returncode == 0:
            missed += 1
        print(("CAUGHT " if caught else "MISSED ") + name + (f": {len(caught)} tests, e.g. {caught[0]}" if caught else ""))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
