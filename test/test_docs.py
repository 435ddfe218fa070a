"""The documentation points at things that exist: links, anchors, paths and code names.

Checks README.md, bench/README.md and docs/*.md without ROS and without importing the
package: relative links resolve to a file (and a heading, by GitHub's slug rule), backticked
repository paths exist, dotted names of the package's modules resolve in the source (by
its syntax tree), docs/architecture.md names every module, and README.md stays short.
"""

from __future__ import annotations

import ast
import re
import unicodedata
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "gnc_replay"
DOCS = sorted([ROOT / "README.md", ROOT / "bench" / "README.md", *(ROOT / "docs").glob("*.md")])
README_MAX_LINES = 250

#: Backticked paths starting with these are repository paths.
REPO_DIRS = ("src", "test", "bench", "config", "docs", "tools", "msg", "bags")
#: ... and with these, paths inside ``src/gnc_replay`` (as docs/architecture.md writes them).
PACKAGE_DIRS = ("core", "nodes", "io", "graph", "verbs", "sim")
#: Backticked text that is a pattern, not one path.
PATTERN = re.compile(r"[<>*{}…]")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
CODE = re.compile(r"`([^`\n]+)`")
DOTTED = re.compile(r"(?<![\w./-])((?:gnc_replay\.)?[a-z_][a-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")
MEMBER = re.compile(r"(?<![\w./-])([A-Z][A-Za-z0-9]*)\.([a-z_][a-z0-9_]*)")
FILE_SUFFIX = re.compile(r"\.(py|json|yaml|yml|csv|md|png|txt|xml|tls|bc|tsc|tf|db3|mcap|msg)$")


def _prose(path: Path) -> str:
    """The file's text without its fenced code blocks."""
    return FENCE.sub("", path.read_text(encoding="utf-8"))


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip()).lower()
    kept = "".join(c for c in text if c in " -_" or unicodedata.category(c)[0] in "LMN")
    return kept.replace(" ", "-")


@cache
def _anchors(path: Path) -> frozenset[str]:
    seen: dict[str, int] = {}
    anchors = set()
    for line in _prose(path).splitlines():
        match = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not match:
            continue
        slug = _slug(match.group(1))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return frozenset(anchors)


def _doc_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("doc", DOCS, ids=_doc_id)
def test_relative_links_resolve(doc: Path) -> None:
    bad = []
    for target in LINK.findall(_prose(doc)):
        if re.match(r"[a-z]+:", target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = (doc.parent / file_part).resolve() if file_part else doc
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not bad, f"{_doc_id(doc)}: " + "; ".join(bad)


def _paths(text: str) -> list[str]:
    words = [w for span in CODE.findall(text) for w in span.split()]
    return [w.split("::")[0].strip("[](),;:").rstrip(".") for w in words if not PATTERN.search(w)]


@pytest.mark.parametrize("doc", DOCS, ids=_doc_id)
def test_backticked_paths_exist(doc: Path) -> None:
    bad = []
    for word in _paths(_prose(doc)):
        head = word.split("/")[0]
        if "/" not in word:
            continue
        if head in REPO_DIRS:
            found = (ROOT / word).exists()
        elif head == "gnc_replay":
            found = (ROOT / "src" / word).exists()
        elif head in PACKAGE_DIRS:
            found = any((PACKAGE / f"{word}{s}").exists() for s in ("", ".py"))
        else:
            continue
        if not found:
            bad.append(word)
    assert not bad, f"{_doc_id(doc)} names missing paths: {bad}"


def _module_file(parts: list[str]) -> Path | None:
    base = PACKAGE.joinpath(*parts)
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.exists():
            return candidate
    return None


@cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def _names(body: list[ast.stmt]) -> dict[str, ast.AST]:
    names: dict[str, ast.AST] = {}
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names[node.name] = node
        elif isinstance(node, ast.Assign):
            names.update((t.id, node) for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = node
        elif isinstance(node, ast.ImportFrom | ast.Import):
            names.update(((a.asname or a.name).split(".")[0], node) for a in node.names)
        elif isinstance(node, ast.If | ast.Try):
            names.update(_names(node.body))
    return names


def _lazy_names(module: ast.Module) -> set[str]:
    """Names a module's ``__getattr__`` may load (string constants of the module)."""
    if "__getattr__" not in _names(module.body):
        return set()
    return {
        n.value
        for n in ast.walk(module)
        if isinstance(n, ast.Constant) and isinstance(n.value, str)
    }


def _resolves(dotted: str) -> bool:
    parts = dotted.removeprefix("gnc_replay.").split(".")
    split = max((i for i in range(1, len(parts) + 1) if _module_file(parts[:i])), default=0)
    if split == 0:
        return True  # not a name of this package (a config key, a file name, ...)
    module = _tree(_module_file(parts[:split]))  # type: ignore[arg-type]
    scope: ast.AST = module
    for i, name in enumerate(parts[split:]):
        names = _names(getattr(scope, "body", []))
        if name in names:
            scope = names[name]
            if isinstance(scope, ast.ImportFrom) and scope.module:
                return _resolves_import(scope, parts[:split], name, parts[split + i + 1 :])
            continue
        if i == 0 and name in _lazy_names(module):
            return True
        # a class member may also be an instance attribute set in a method
        return isinstance(scope, ast.ClassDef) and _has_member(scope, name)
    return True


def _resolves_import(node: ast.ImportFrom, where: list[str], name: str, rest: list[str]) -> bool:
    """Follow ``from X import name`` to X (relative imports from the module ``where``)."""
    package = where if _module_file(where).name == "__init__.py" else where[:-1]  # type: ignore[union-attr]
    base = package[: len(package) - node.level + 1] if node.level else []
    module = [*base, *node.module.split(".")] if node.module else base  # type: ignore[union-attr]
    if module[:1] == ["gnc_replay"]:
        module = module[1:]
    elif not node.level:
        return True  # imported from outside the package
    return _resolves(".".join([*module, name, *rest]))


@pytest.mark.parametrize("doc", DOCS, ids=_doc_id)
def test_dotted_names_of_the_package_exist(doc: Path) -> None:
    bad = []
    for span in CODE.findall(_prose(doc)):
        for dotted in DOTTED.findall(span):
            if not FILE_SUFFIX.search(dotted) and not _resolves(dotted):
                bad.append(dotted)
    assert not bad, f"{_doc_id(doc)} names missing modules or objects: {bad}"


@cache
def _classes() -> dict[str, list[ast.ClassDef]]:
    classes: dict[str, list[ast.ClassDef]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.ClassDef):
                classes.setdefault(node.name, []).append(node)
    return classes


def _has_member(cls: ast.ClassDef, name: str) -> bool:
    return name in _names(cls.body) or any(
        isinstance(n, ast.Attribute) and n.attr == name for n in ast.walk(cls)
    )


@pytest.mark.parametrize("doc", DOCS, ids=_doc_id)
def test_members_of_the_package_classes_exist(doc: Path) -> None:
    bad = []
    for span in CODE.findall(_prose(doc)):
        for cls, member in MEMBER.findall(span):
            found = _classes().get(cls)
            if found and not any(_has_member(c, member) for c in found):
                bad.append(f"{cls}.{member}")
    assert not bad, f"{_doc_id(doc)} names missing members: {bad}"


def test_architecture_names_every_module() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [
        str(p.relative_to(PACKAGE))
        for p in sorted(PACKAGE.rglob("*.py"))
        if p.stem not in {"__init__", "__main__"} and not re.search(rf"\b{p.stem}\b", text)
    ]
    assert not missing, f"docs/architecture.md does not name: {missing}"


def test_readme_stays_short() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines (> {README_MAX_LINES})"


def test_packaging_is_linked() -> None:
    linked = {
        (doc.parent / t.partition("#")[0]).resolve()
        for doc in DOCS
        for t in LINK.findall(_prose(doc))
    }
    assert (ROOT / "docs" / "packaging.md").resolve() in linked
