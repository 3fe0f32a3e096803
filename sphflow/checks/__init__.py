"""Verification runs and the benchmark, one module each, shared by the tests and the command line.

- ``dam_break``: the Koshizuka & Oka (1996) dam break against DualSPHysics 5.0 and the experiment;
- ``hydrostatic``: a settled tank against rho0 g (H - z);
- ``inflow_2d``: the reference paper's 2D inflow test (Fig. 5) on its three fixed channels;
- ``bench``: the fixed 3D benchmark (``sphflow bench``).

Each check runs a scene against a reference it cannot be tuned to and returns the comparison as
plain data (the tests assert on it); its ``check`` function writes that data and a picture
(plotted with sphflow.report.figures) and prints what it found (``sphflow check NAME``). No
production run goes through here: a study's runs are sphflow.run.
"""
