"""The architecture's layers, read from the source: no import runs upwards, and no module
imports another package's private names.

The packages, bottom to top: ``softcontact_env`` < ``baselines`` < ``agents`` <
``leaderboard``. Inside ``softcontact_env`` the sub-packages are layered too (a module may
import only from its own layer or the ones below it). Imports anywhere in a file count,
function-level ones included; ``typing.TYPE_CHECKING`` blocks do not exist here."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("softcontact_env", "baselines", "agents", "leaderboard")

#: softcontact_env's modules and sub-packages by layer, bottom first
ENV_LAYERS = (
    {"tools.io", "kernels"},
    {"config"},
    {"physics"},
    {"task", "groundtruth", "metrics"},
    {"backends"},
    {"envs", "__init__"},
    {"rollout"},
    {"tools", "perf"},
)


def _modules():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            yield ".".join(parts), path


def _imports(path: Path, module: str):
    """(imported module, imported name or None, line) of every import in the file."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # a relative import, resolved against the importing package
                pkg = module.split(".")
                is_pkg = path.name == "__init__.py"
                pkg = pkg if is_pkg else pkg[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join([*pkg, base] if base else pkg)
            for a in node.names:
                yield base, a.name, node.lineno


def _env_layer(module: str) -> int:
    """The layer of a softcontact_env module (``softcontact_env.physics.tissue`` -> 2)."""
    rest = module.split(".")[1:] or ["__init__"]
    for depth in (2, 1):
        key = ".".join(rest[:depth])
        for i, layer in enumerate(ENV_LAYERS):
            if key in layer:
                return i
    raise AssertionError(f"{module}: not in ENV_LAYERS; add it to its layer")


def _resolve(target: str, name: str | None) -> str:
    """The module an import refers to (``from softcontact_env import envs`` -> ``..envs``)."""
    if name is not None:
        candidate = f"{target}.{name}"
        rel = Path(*candidate.split("."))
        if (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file():
            return candidate
    return target


def _violations():
    upward, private = [], []
    for module, path in _modules():
        top = module.split(".")[0]
        for target, name, line in _imports(path, module):
            target_top = target.split(".")[0]
            if target_top not in PACKAGES:
                continue
            where = (
                f"{path.name if not path.is_relative_to(ROOT) else path.relative_to(ROOT)}:{line}"
            )
            resolved = _resolve(target, name)
            if PACKAGES.index(target_top) > PACKAGES.index(top):
                upward.append(f"{where}: {module} imports {resolved} (a higher package)")
            elif top == target_top == "softcontact_env":
                if _env_layer(resolved) > _env_layer(module):
                    upward.append(f"{where}: {module} imports {resolved} (a higher layer)")
            private_name = name is not None and name.startswith("_") and not name.startswith("__")
            private_module = any(p.startswith("_") and p != "__init__" for p in target.split("."))
            if target_top != top and (private_name or private_module):
                private.append(f"{where}: {module} imports {target}.{name or ''}")
    return upward, private


@pytest.mark.slow
def test_no_import_runs_upwards():
    upward, _ = _violations()
    assert not upward, "\n".join(upward)


def test_no_private_name_is_imported_from_another_package():
    _, private = _violations()
    assert not private, "\n".join(private)


@pytest.mark.parametrize(
    "source, module, expected",
    [
        ("from leaderboard.cli import main\n", "baselines.x", "upward"),
        (
            "from softcontact_env.envs import SoftContactEnv\n",
            "softcontact_env.physics.x",
            "upward",
        ),
        ("from softcontact_env.config.codec import _fail\n", "agents.x", "private"),
        ("from softcontact_env.config import from_dict\n", "agents.x", None),
    ],
)
def test_the_checker_sees_what_it_must(tmp_path, monkeypatch, source, module, expected):
    # the checker itself on one-line modules: a check that cannot fail proves nothing
    path = tmp_path / "x.py"
    path.write_text(source)
    monkeypatch.setattr(
        __name__ + "._modules",
        lambda: iter([(module, path)]),
    )
    upward, private = _violations()
    got = "upward" if upward else "private" if private else None
    assert got == expected
