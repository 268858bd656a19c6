"""GUI panels of the viewer, one module each: ``build_<name>_panel(server, state, ...) -> <Name>Panel``."""
