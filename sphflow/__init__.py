"""sphflow: SPH simulation of supercritical flow in circular conduit bends."""

from .kernel_cache import use_versioned_cache

__version__ = "0.1.0"

# before any kernel's module is imported (sphflow.kernel_cache says why)
use_versioned_cache()
