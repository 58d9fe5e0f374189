"""Default calibration grid, in motor values (kept apart so the CLI can show it without OpenCV).

Through the linkages (about 0.7) these cover the env's target region, +/-20 x +/-15 deg of camera
angle, with the vergence of its nearest targets and a build's horn offsets and camera mount: a
target 20 deg to the side at 0.6 m (the nearest depth, `dijit_gym/envs/targets.py`) asks the eye on
the far side to turn 20 + 5.5 deg (its vergence over half the 115 mm baseline), about 36 motor deg.
Pan -35..35 therefore left build 100's left eye two protocol saccades planned beyond the grid on
twin version 3 (the sweep ended at its edge: a target 44 px from the image centre that the edge's
state brought within 19 px); -40..40 leaves none on the controller table's builds. Twin version 0's
+/-30 x +/-22 left a few per build. The 20 x 14 board at 0.7 m is seen in every view
(`dijit_gym/markers.py`); where a board leaves the image, those views are extrapolated
(`mapping.py`).
"""

STEP_DEG = 5
PAN_RANGE = (-40, 40)
TILT_RANGE = (-25, 25)
