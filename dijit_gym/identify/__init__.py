"""Identification: one physical unit's build fitted to its calibration sweep (`dijit identify`).

`parameters`: the fitted parameters as a vector, their scales, the design build the fit starts
from. `fit`: the least-squares fit on the ChArUco corners' reprojection error through the twin's
own kinematics and optics, with standard errors and the parameters the sweep does not observe.
The result is a `BuildParams`, kept as a build file (`dijit_gym.sim.build_file`).
"""
