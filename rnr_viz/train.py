"""Training entry point: ``python -m rnr_viz.train <autoencoder|localizer|stopper> [options]``.

Each trainer lives in ``rnr_viz/training/train_<name>.py`` with a ``main(argv: list[str])``.
"""

import importlib
import sys

TRAINERS = {"autoencoder": "rnr_viz.training.train_autoencoder", "localizer": "rnr_viz.training.train_localizer",
            "stopper": "rnr_viz.training.train_stopper"}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m rnr_viz.train <trainer> [options]\ntrainers: " + ", ".join(TRAINERS))
        return 0
    name = argv[0]
    if name not in TRAINERS:
        print(f"error: unknown trainer {name!r}; choose from: {', '.join(TRAINERS)}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(TRAINERS[name])
    except ModuleNotFoundError as e:
        print(f"error: trainer {name!r} is not available yet ({e})", file=sys.stderr)
        return 2
    module.main(argv[1:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
