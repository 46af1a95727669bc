"""Who may import whom (DESIGN.md §2): ``hal`` is the ground floor, ``flightsw`` stands on
it, ``fakes`` (the world and the emulated board's surroundings) beside ``flightsw``,
``tools`` on top. The imports that still break the rule are listed by name below, each
with the issue that removes it; the list may only shrink — a new one fails, and so does
a listed one that is gone (take it off the list)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).parent.parent
PACKAGES = ("flightsw", "hal", "fakes", "tools")
# package -> the packages it may import
ALLOWED = {
    "hal": set(),
    "flightsw": {"hal"},
    "fakes": {"hal"},
    "tools": {"hal", "flightsw", "fakes"},
}
KNOWN: set[tuple[str, str]] = set()  # none left: the truth world is its own (#28)


def imports() -> set[tuple[str, str]]:
    """(file, module) for every absolute import of one of our packages, at any depth
    (an import inside a function counts: it runs all the same)."""
    found = set()
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    if name.split(".")[0] in PACKAGES:
                        found.add((path.relative_to(ROOT).as_posix(), name))
    return found


def breaking_the_rule() -> set[tuple[str, str]]:
    out = set()
    for file, module in imports():
        source, target = file.split("/")[0], module.split(".")[0]
        if target != source and target not in ALLOWED[source]:
            out.add((file, module))
    return out


def test_no_package_imports_a_floor_it_may_not_beyond_the_listed_ones():
    new = breaking_the_rule() - KNOWN
    assert not new, f"imports against DESIGN.md §2: {sorted(new)}"


def test_the_list_of_known_exceptions_only_shrinks():
    gone = KNOWN - breaking_the_rule()
    assert not gone, f"no longer imported, take them off KNOWN: {sorted(gone)}"


def test_the_bus_layer_names_none_of_its_fakes():
    """``open_bus`` finds ``sim://`` through an entry point, not an import."""
    assert not [m for f, m in imports() if f.startswith("hal/") and m.startswith("fakes")]


def test_no_import_circle_between_packages_beyond_the_listed_exceptions():
    edges = {
        (f.split("/")[0], m.split(".")[0])
        for f, m in imports() - KNOWN
        if f.split("/")[0] != m.split(".")[0]
    }

    def reaches(a: str, b: str, seen: frozenset[str] = frozenset()) -> bool:
        return any(
            y == b or (y not in seen and reaches(y, b, seen | {y})) for x, y in edges if x == a
        )

    assert not [p for p in PACKAGES if reaches(p, p)]


def _module(file: str) -> str:
    return file.removesuffix(".py").removesuffix("/__init__").replace("/", ".")


def _resolve(name: str, modules: set[str]) -> str | None:
    """The module of ours that ``import name`` (or ``from name import …``) loads last."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def test_the_interface_document_stands_on_nothing_of_ours():
    """``hal.icd`` (codec, board design, pointing laws) is what both computers share: it
    imports no other module of the project, so either side can take it alone."""
    assert not [(f, m) for f, m in imports() if f.startswith("hal/icd/")]


def test_the_flight_software_knows_the_board_only_through_the_bus_and_the_icd():
    """The OBC talks to a bus and reads the ICD; it never knows which back end or that the
    PIC on the other side may be an emulator."""
    used = {m for f, m in imports() if f.startswith("flightsw/") and m.startswith("hal")}
    assert {m for m in used if not m.startswith(("hal.icd", "hal.bus"))} == set()


def test_no_module_import_circle():
    """Between modules, not only packages: a circle means two modules are one."""
    modules = {
        _module(p.relative_to(ROOT).as_posix())
        for package in PACKAGES
        for p in (ROOT / package).rglob("*.py")
    }
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for file, name in imports():
        target = _resolve(name, modules)
        source = _module(file)
        if target and target != source and not source.startswith(target + "."):
            graph[source].add(target)
    done: set[str] = set()

    def circle_from(m: str, path: list[str]) -> list[str] | None:
        if m in path:
            return path[path.index(m) :] + [m]
        if m in done:
            return None
        for n in sorted(graph[m]):
            if found := circle_from(n, path + [m]):
                return found
        done.add(m)
        return None

    circles = [c for m in sorted(modules) if (c := circle_from(m, []))]
    assert not circles, f"import circle: {' -> '.join(circles[0])}"


def test_the_emulated_pic_stands_on_the_icd_alone_and_the_bus_layer_knows_no_pic():
    """``hal.pic`` is the other computer: it shares the ICD with the OBC and nothing else;
    the bus back ends carry bytes and know neither side's meaning of them."""
    pic = {m for f, m in imports() if f.startswith("hal/pic/")}
    assert {m for m in pic if not m.startswith(("hal.icd", "hal.pic"))} == set()
    bus_files = [f for f, _ in imports() if f.startswith("hal/") and f.count("/") == 1]
    assert not [
        (f, m) for f, m in imports() if f in bus_files and m.startswith(("hal.pic", "hal.icd"))
    ]
