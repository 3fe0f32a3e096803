"""Production runs, one module per run kind: a study's run goes scene -> simulation -> probes ->
run file here, never through verification code (sphflow.checks).

- ``inflow_2d``: the seed's 2D inflow test (a channel_2d scene) as a study's run.

The conduit run kind (pipe bend, straight pipe) is still sphflow.runner, which hands a
channel_2d configuration to ``inflow_2d``.
"""
