"""rnr-viz demo: ``python app.py [--scene PATH] [--port 8080] ...`` serves the RNR-Map viewer (see ``--help``)."""

from rnr_viz.viewer.app import main

if __name__ == "__main__":
    raise SystemExit(main())
