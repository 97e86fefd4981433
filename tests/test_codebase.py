"""The code keeps its own rules: documented public API, one-way dependencies, README = CI."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import learig

ROOT = Path(__file__).parents[1]
SRC = ROOT / "src" / "learig"


def _modules():
    for info in pkgutil.walk_packages(learig.__path__, "learig."):
        if not info.name.endswith("__main__"):  # importing it runs the CLI
            yield info.name


def test_every_public_function_and_class_is_documented():
    missing = []
    for name in _modules():
        mod = importlib.import_module(name)
        if not mod.__doc__:
            missing.append(name)
        for attr, obj in vars(mod).items():
            if attr.startswith("_") or getattr(obj, "__module__", None) != name:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                if not inspect.getdoc(obj):
                    missing.append(f"{name}.{attr}")
                if inspect.isclass(obj):
                    for m_name, m in vars(obj).items():
                        if (not m_name.startswith("_") and inspect.isfunction(m)
                                and not inspect.getdoc(m)):
                            missing.append(f"{name}.{attr}.{m_name}")
    assert not missing, f"undocumented: {missing}"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _files(sub: str):
    return sorted((SRC / sub).rglob("*.py")) if (SRC / sub).is_dir() else []


def test_physics_is_io_free():
    banned = ("can", "cantools", "zenoh", "mcap", "rerun", "learig.drivers", "learig.rig",
              "learig.logs", "socket", "subprocess", "yaml")
    for f in _files("plant_rt/physics"):
        bad = [m for m in _imports(f) if m.split(".")[0] in banned or m.startswith(banned)]
        assert not bad, f"{f.relative_to(ROOT)} imports {bad}"
        assert "open(" not in f.read_text(), f"{f.relative_to(ROOT)} opens files"


def test_dependency_directions():
    rules = {
        "drivers": ("learig.plant_rt.physics", "learig.plant_rt.offline", "learig.rig",
                    "learig.plant_rt.loop"),
        "plant_rt": ("learig.rig", "learig.drivers.emulated"),
        "calibration": ("learig.rig",),
        "logs": ("learig.plant_rt", "learig.drivers", "learig.calibration", "learig.rig",
                 "learig.test_sequences"),
    }
    for part, banned in rules.items():
        for f in _files(part):
            bad = [m for m in _imports(f) if m.startswith(banned)]
            assert not bad, f"{f.relative_to(ROOT)} imports {bad}"


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"```(?:sh|bash)\n(.*?)```", readme, flags=re.S)
    test_cmd = next(c.strip() for c in commands if "scripts/test" in c)
    assert test_cmd in (ROOT / ".ci" / "run").read_text()
    assert "pytest" in (ROOT / "scripts" / "test").read_text()
    main_cmd = next(c.strip() for c in commands if ".venv/bin/learig " in c)
    assert "pip install" in main_cmd



#: Functions whose bits depend on the CPU (numpy's SIMD dispatch, glibc's FMA builds,
#: OpenBLAS's kernels); the loop's code uses learig.numerics instead.
_CPU_DEPENDENT = {
    "np": {"exp", "expm1", "exp2", "log", "log1p", "log2", "log10", "sin", "cos", "tan",
           "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh", "power",
           "float_power", "hypot", "cbrt", "dot", "matmul", "inner", "einsum"},
    "math": {"exp", "expm1", "log", "log1p", "log2", "log10", "sin", "cos", "tan", "asin",
             "acos", "atan", "atan2", "sinh", "cosh", "tanh", "pow", "hypot", "cbrt"},
}
#: Analysis functions beside the loop's code, never called by it.
_ANALYSIS_ONLY = {("quarter_car.py", "natural_frequencies")}


def _cpu_dependent_calls(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    found = []

    def visit(node: ast.AST, func: str) -> None:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            func = node.name
        if (path.name, func) in _ANALYSIS_ONLY:
            return
        if isinstance(node, ast.Attribute):
            base = node.value
            name = base.id if isinstance(base, ast.Name) else ""
            name = "np" if name == "numpy" else name
            if node.attr in _CPU_DEPENDENT.get(name, ()) or node.attr == "linalg" or (
                    isinstance(base, ast.Attribute) and base.attr == "linalg"):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
        # ** is libm's or numpy's pow(), but for an integer literal exponent or base
        pow_ = isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow) and not any(
            isinstance(v, ast.Constant) and type(v.value) is int for v in (node.left, node.right))
        if pow_ or (isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult)):
            found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
        for child in ast.iter_child_nodes(node):
            visit(child, func)

    visit(tree, "")
    return found


def test_the_loop_uses_cpu_independent_numerics():
    """What the closed loop runs (physics, plant models, the drive, the controllers, the
    LEA and the sequence steps' road and steer inputs) calls nothing whose last bits
    differ between CPUs, so a run is the same on every machine (tests/test_perf_golden)."""
    files = [*_files("plant_rt/physics"), *_files("control"), *_files("drivers"),
             SRC / "lea.py", SRC / "plant_rt" / "models.py", SRC / "plant_rt" / "loop.py",
             SRC / "test_sequences" / "steps.py"]
    found = [hit for f in files for hit in _cpu_dependent_calls(f)]
    assert not found, "\n".join(found)
