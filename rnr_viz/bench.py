"""Benchmark entry point: ``python -m rnr_viz.bench <name> [options]``.

Each benchmark lives in ``rnr_viz/benchmarks/<name>.py`` with a ``main(argv: list[str]) -> dict`` that prints a table
and writes ``benchmarks/results/<name>.json`` through :func:`rnr_viz.benchmarks.common.save_results`.
"""

import importlib
import pkgutil
import sys

import rnr_viz.benchmarks as _pkg


def available() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(_pkg.__path__) if m.name != "common" and not m.name.startswith("_"))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = available()
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m rnr_viz.bench <name> [options]\nbenchmarks: " + ", ".join(names))
        return 0
    name = argv[0]
    if name not in names:
        print(f"error: unknown benchmark {name!r}; choose from: {', '.join(names)}", file=sys.stderr)
        return 2
    module = importlib.import_module(f"rnr_viz.benchmarks.{name}")
    module.main(argv[1:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
