"""The SPH solver core (numba CPU kernels) and its orchestrator."""
