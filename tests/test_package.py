"""What `import sb3_hacl` costs and keeps stable."""

import subprocess
import sys

import pytest


def test_import_does_not_pull_in_plotting_or_the_benchmark():
    heavy = "('matplotlib', 'scipy', 'ray', 'sb3_hacl_bench')"
    code = f"import sys, sb3_hacl; print(sorted(m for m in {heavy} if m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "[]"


def test_moved_names_stay_importable_from_their_old_places():
    from sb3_hacl.delta import make_task_env as old
    from sb3_hacl.envs import make_task_env

    assert old is make_task_env


def _module_imports():
    """Each module of the library and the benchmark -> those it imports (module level, in functions, TYPE_CHECKING)."""
    import ast
    import pathlib

    import sb3_hacl
    import sb3_hacl_bench

    names = {}
    for package in (sb3_hacl, sb3_hacl_bench):
        root = pathlib.Path(package.__file__).parent
        for path in root.rglob("*.py"):
            parts = (package.__name__, *path.relative_to(root).with_suffix("").parts)
            names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in names.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sb3_hacl"):
                found |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
            elif isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names}
        graph[name] = {other for other in found if other in names and other != name}
    return graph


def test_no_module_imports_a_module_that_imports_it_back():
    graph = _module_imports()
    assert "sb3_hacl.wrappers.option" in graph["sb3_hacl.wrappers"]  # the parser sees imports

    def reaches(start, goal, seen):
        for other in graph[start]:
            # a package and its own submodules import each other by construction: not a cycle
            if other.startswith(start + ".") or start.startswith(other + "."):
                continue
            if other == goal or (other not in seen and reaches(other, goal, seen | {other})):
                return True
        return False

    cycles = [name for name in graph if reaches(name, name, {name})]
    assert cycles == []


def test_the_library_imports_the_benchmark_only_where_sb3_hacl_bench_runs_it():
    """The benchmark lives beside the library: only the CLI's ``bench`` command imports it (lazily)."""
    graph = _module_imports()
    users = sorted(
        name
        for name, found in graph.items()
        if name.startswith("sb3_hacl.") and any(other.startswith("sb3_hacl_bench") for other in found)
    )
    assert users == ["sb3_hacl.cli"]


def test_every_public_name_has_an_api_page_in_the_docs_site():
    import re
    from pathlib import Path

    import sb3_hacl

    api = Path(__file__).resolve().parents[1] / "docs" / "api"
    index = (api / "index.md").read_text()
    for name in sb3_hacl.__all__:
        if name == "__version__":
            continue
        page = api / f"{name}.md"
        assert page.exists(), f"docs/api/{name}.md is missing"
        assert re.search(rf"\.\. auto(class|function):: sb3_hacl\.[\w.]+\.{name}$", page.read_text(), re.M), page
        assert re.search(rf"^{name}$", index, re.M), f"docs/api/index.md does not list {name}"


def test_sb3_hacl_bench_without_the_benchmark_installed_says_how_in_one_line(monkeypatch):
    from sb3_hacl.cli import main

    monkeypatch.setitem(sys.modules, "sb3_hacl_bench", None)  # as in an environment with the wheel only
    monkeypatch.setitem(sys.modules, "sb3_hacl_bench.commands", None)
    with pytest.raises(SystemExit, match=r"the benchmark is not installed.*pip install -e benchmarks"):
        main(["bench", "report", "nowhere"])
