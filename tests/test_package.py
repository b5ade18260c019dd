"""What `import sb3_hacl` costs and keeps stable."""

import subprocess
import sys


def test_import_does_not_pull_in_plotting_or_the_benchmark():
    heavy = "('matplotlib', 'scipy', 'ray', 'sb3_hacl.bench')"
    code = f"import sys, sb3_hacl; print(sorted(m for m in {heavy} if m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "[]"


def test_moved_names_stay_importable_from_their_old_places():
    from sb3_hacl.delta import make_task_env as old
    from sb3_hacl.envs import make_task_env

    assert old is make_task_env
