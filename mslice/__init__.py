"""mslice: slicer and trajectory compiler for projector-guided mobile 3D printing."""

__version__ = "0.1.0"
