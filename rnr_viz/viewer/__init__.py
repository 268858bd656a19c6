"""The viser demo (the only layer that imports viser): app, state, session, scene nodes and panels.

``python app.py`` runs :func:`rnr_viz.viewer.app.main`; tests call :func:`build_app` on port 0 and ``stop()``.
"""

from rnr_viz.viewer.app import AppConfig as AppConfig
from rnr_viz.viewer.app import build_app as build_app
from rnr_viz.viewer.app import run as run
from rnr_viz.viewer.controller import RnrVizApp as RnrVizApp
from rnr_viz.viewer.scenes import SceneFileError as SceneFileError
from rnr_viz.viewer.session import Session as Session
from rnr_viz.viewer.state import AppState as AppState
from rnr_viz.viewer.state import ViewSettings as ViewSettings

__all__ = ["AppConfig", "AppState", "RnrVizApp", "SceneFileError", "Session", "ViewSettings", "build_app", "run"]
