"""Default calibration grid, in motor values (kept apart so the CLI can show it without OpenCV).

Through the linkages (about 0.7) these cover the env's target region, +/-20 x +/-15 deg of camera
angle, with a margin of about one grid step for a build's horn offsets and camera mount: no
saccade of the paper's protocol on a seeded build is planned beyond the grid (twin version 0's
+/-30 x +/-22 left a few per build). The 20 x 14 board at 0.7 m is seen in every view (`dijit_gym/markers.py`);
where a board leaves the image, those views are extrapolated (`mapping.py`).
"""

STEP_DEG = 5
PAN_RANGE = (-35, 35)
TILT_RANGE = (-25, 25)
