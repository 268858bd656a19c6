"""rnr-viz: Renderable Neural Radiance Map (RNR-Map, CVPR 2023) reimplemented, with an interactive viser demo."""

__version__ = "0.1.0"
