"""The project stands on its own: no file cites the internal specification it was built from."""

from __future__ import annotations

import subprocess
from importlib import resources
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The internal specification's file name (built so that this file does not contain it).
NAME = "SPEC" + ".md"
#: Files allowed to cite it: none.
ALLOWED: set[str] = set()


def _repository_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=60)
        names = [n for n in out.stdout.decode("utf-8").split("\0") if n]
    except (OSError, subprocess.SubprocessError):  # not a git checkout: walk the tree
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*")
                 if p.is_file() and not {".git", "__pycache__", ".venv", "build"} & set(p.parts)]
    return [ROOT / n for n in names]


def _cites(path: Path) -> bool:
    try:
        return NAME in path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):  # binary files (figures) cannot cite anything readable
        return False


def test_no_repository_file_cites_the_internal_specification() -> None:
    files = _repository_files()
    assert any(f.name == "README.md" for f in files)
    citing = sorted(str(f.relative_to(ROOT)) for f in files if _cites(f))
    assert [c for c in citing if c not in ALLOWED] == []


def test_no_installed_package_file_cites_it() -> None:
    pkg = resources.files("flexjoint")
    seen = 0
    stack = [pkg]
    while stack:
        node = stack.pop()
        for child in node.iterdir():
            if child.name == "__pycache__":
                continue
            if child.is_dir():
                stack.append(child)
                continue
            seen += 1
            rel = "src/flexjoint/" + str(Path(str(child)).relative_to(Path(str(pkg))))
            if rel in ALLOWED:
                continue
            try:
                text = child.read_text(encoding="utf-8")
            except (UnicodeDecodeError, OSError):
                continue
            assert NAME not in text, rel
    assert seen > 10


def test_help_texts_and_docs_cite_the_project_docs() -> None:
    import contextlib
    import io

    from flexjoint.cli import main

    for argv in ([], ["simulate"], ["analyze"], ["tune"], ["reproduce"]):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
            main([*argv, "--help"])
        text = buf.getvalue()
        assert "docs/method.md" in text and NAME not in text, argv
    method = (ROOT / "docs" / "method.md").read_text(encoding="utf-8")
    for section in ("## 1. The plant", "## 2. Simulation conventions", "## 3. References", "## 4. Controllers",
                    "## 5. Tuning", "## 6. Stability analysis", "## 7. What `flexjoint reproduce` produces",
                    "## 8. Command-line contract"):
        assert section in method, section
    assert "docs/method.md" in (ROOT / "README.md").read_text(encoding="utf-8")
