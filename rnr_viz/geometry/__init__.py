"""Pure numpy / torch geometry: poses, cameras, grids. No I/O."""

from rnr_viz.geometry.camera import Intrinsics as Intrinsics
from rnr_viz.geometry.transforms import Pose2D as Pose2D
