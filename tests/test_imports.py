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
KNOWN = {
    # The Appendix G codec and the board's design values still live in flightsw (#22).
    ("hal/pic/board.py", "flightsw"),
    ("hal/pic/control.py", "flightsw"),
    ("hal/pic/control.py", "flightsw.protocol"),
    ("hal/pic/emulator.py", "flightsw"),
    ("hal/pic/firmware.py", "flightsw"),
    # The truth world and the front ends borrow the flight software's models and
    # constants (#28); the fault injector reads the codec (#22).
    ("fakes/faults.py", "flightsw"),
    ("fakes/frontends.py", "flightsw"),
    ("fakes/world/albedo.py", "flightsw.ads.models.albedo"),
    ("fakes/world/dynamics.py", "flightsw.ads.dynamics"),
    ("fakes/world/dynamics.py", "flightsw.ads.quaternion"),
    ("fakes/world/dynamics.py", "flightsw.vec"),
    ("fakes/world/ephemeris.py", "flightsw.ads.models.frames"),
    ("fakes/world/ephemeris.py", "flightsw.ads.models.timescales"),
    ("fakes/world/ephemeris.py", "flightsw.vec"),
    ("fakes/world/orbit.py", "flightsw.ads.dynamics"),
    ("fakes/world/orbit.py", "flightsw.ads.models.timescales"),
    ("fakes/world/vec.py", "flightsw.vec"),
    ("fakes/world/world.py", "flightsw.ads.models"),
    ("fakes/world/world.py", "flightsw.ads.models.frames"),
    ("fakes/world/world.py", "flightsw.ads.models.timescales"),
    ("fakes/world/world.py", "flightsw.ads.quaternion"),
    ("fakes/world/world.py", "flightsw.vec"),
}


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
