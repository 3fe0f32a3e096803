"""sphflow: SPH simulation of supercritical flow in circular conduit bends."""

__version__ = "0.1.0"
