"""
Sharpness check of the tests: apply one deliberate bug at a time to the paper's core (the graph,
the curriculum) or the hierarchy (Eq. 2 and Eq. 6, the option's end, the soft reset, the
conductor's update, the expansion gate), run the tests of that part, and report which tests catch
it. Every mutant must be caught.

    .venv/bin/python scripts/mutation_check.py [SUBSTRING]   # only the mutants whose name has it

Sources are restored after each mutant, also on error.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTS = ["tests/test_graph.py", "tests/test_curriculum.py", "tests/test_delta.py"]
HIERARCHY_TESTS = [
    "tests/test_rewards.py",
    "tests/test_option_wrapper.py",
    "tests/test_conductor.py",
    "tests/test_config.py",
    "tests/test_curriculum.py",
]

SINGLE_PASS = """        added, previous = 0, None
        for point in used:
            added += self._add_macros(point[None])[0]
            current = int(self._nearest(point[None], self._positions[: self._n])[0][0])
            if previous is not None and previous != current:
                self._adjacency[previous, current] = self._adjacency[current, previous] = True
            previous = current
        self._version += 1
"""

# name -> (file, exact text to replace, replacement[, the tests that must catch it])
MUTANTS: dict[str, tuple[str, ...]] = {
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
        "            if added or not self._adjacency[src[moved], dst[moved]].all():\n"
        "                self._version += 1\n"
        "            self._adjacency[src[moved], dst[moved]] = True\n"
        "            self._adjacency[dst[moved], src[moved]] = True\n"
        "        elif added:\n"
        "            self._version += 1\n",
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
    # --- the hierarchy -----------------------------------------------------------------------------
    "Eq. 6 (vectorised): the step-limit penalty rewarded": (
        "sb3_hacl/rewards.py",
        "c2 * np.asarray(reached, dtype=float) - c2 * np.asarray(exceeded, dtype=float) - c3",
        "c2 * np.asarray(reached, dtype=float) + c2 * np.asarray(exceeded, dtype=float) - c3",
        *HIERARCHY_TESTS,
    ),
    "Eq. 6 (per step): the step cost's sign flipped": (
        "sb3_hacl/rewards.py",
        "alpha * (c2 * reached - c2 * exceeded - c3)",
        "alpha * (c2 * reached - c2 * exceeded + c3)",
        *HIERARCHY_TESTS,
    ),
    "Eq. 2: the extrinsic return subtracted": (
        "sb3_hacl/rewards.py",
        "c1 * np.asarray(target_reached, dtype=float) + np.asarray(extrinsic_return, dtype=float)",
        "c1 * np.asarray(target_reached, dtype=float) - np.asarray(extrinsic_return, dtype=float)",
        *HIERARCHY_TESTS,
    ),
    "option reaches its subgoal anywhere but at it": (
        "sb3_hacl/options.py",
        "reached = state.subgoal_macro >= 0 and nearest == state.subgoal_macro",
        "reached = state.subgoal_macro >= 0 and nearest != state.subgoal_macro",
        *HIERARCHY_TESTS,
    ),
    "option step limit one step late": (
        "sb3_hacl/options.py",
        "exceeded = not reached and state.steps >= config.option_steps",
        "exceeded = not reached and state.steps > config.option_steps",
        *HIERARCHY_TESTS,
    ),
    "a reached subgoal does not end the option": (
        "sb3_hacl/wrappers/option.py",
        "        option_terminated = bool(reached or terminated)\n",
        "        option_terminated = bool(terminated)\n",
        *HIERARCHY_TESTS,
    ),
    "a reached subgoal sends no report": (
        "sb3_hacl/wrappers/option.py",
        "        if reached or exceeded or episode_end:\n",
        "        if exceeded or episode_end:\n",
        *HIERARCHY_TESTS,
    ),
    "hard reset: every option restarts the task": (
        "sb3_hacl/wrappers/option.py",
        "        if self._needs_reset:\n            self._obs, info = self.env.reset(",
        "        if True:\n            self._obs, info = self.env.reset(",
        *HIERARCHY_TESTS,
    ),
    "conductor's advantage sign flipped": (
        "sb3_hacl/conductor.py",
        "advantage = running - self.values[t, m]",
        "advantage = self.values[t, m] - running",
        *HIERARCHY_TESTS,
    ),
    "conductor bootstraps past a terminal high-level step": (
        "sb3_hacl/high_level.py",
        "bootstrap = 0.0 if report.hl_terminal else conductor.value(report.target, report.next_previous)",
        "bootstrap = conductor.value(report.target, report.next_previous)",
        *HIERARCHY_TESTS,
    ),
    "one decision queue per env for both conductors": (
        "sb3_hacl/high_level.py",
        "pending = self._pending.setdefault((env_index, role), [])",
        "pending = self._pending.setdefault((env_index, EXPLORE), [])",
        *HIERARCHY_TESTS,
    ),
    "expansion gate: a success rate above the threshold, not at it": (
        "sb3_hacl/curriculum.py",
        "self.success_rate >= self.success_threshold",
        "self.success_rate > self.success_threshold",
        *HIERARCHY_TESTS,
    ),
    "expansion gate: before the window is full": (
        "sb3_hacl/curriculum.py",
        "if len(self._attempts) >= self.success_window and",
        "if len(self._attempts) >= 1 and",
        *HIERARCHY_TESTS,
    ),
}


def main(only: str = "") -> int:
    missed = 0
    for name, (relative, old, new, *tests) in MUTANTS.items():
        if only not in name:
            continue
        path = ROOT / relative
        original = path.read_text()
        if old not in original:
            print(f"STALE  {name}: the text to mutate is no longer in {relative}")
            missed += 1
            continue
        path.write_text(original.replace(old, new, 1))
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *(tests or TESTS)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                env={**os.environ, "HYPOTHESIS_PROFILE": "ci"},
            )
        finally:
            path.write_text(original)
        caught = [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("FAILED")]
        if not caught:  # passed, or broke the import (a mutant that does not run checks nothing)
            missed += 1
        verdict = "CAUGHT " if caught else ("MISSED " if proc.returncode == 0 else "BROKEN ")
        print(verdict + name + (f": {len(caught)} tests, e.g. {caught[0]}" if caught else ""))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else ""))
