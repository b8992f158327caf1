"""lsgsfw: camera localization in 3D Gaussian Splatting maps (LSGS-Loc) as a plugin framework."""

__version__ = "0.1.0"
