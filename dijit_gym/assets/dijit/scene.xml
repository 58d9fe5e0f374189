<!--
DIJIT on a rigid mount (as in the paper's experiments) facing its calibration board and target.
The ChArUco board and the ArUco target are mocap bodies the task moves; both are generated with
OpenCV (dijit_gym/markers.py). Lights cast no shadows: on a software renderer the shadow map
costs 20-50x (shared/MEASURED.md).
-->
<mujoco model="dijit scene">
  <include file="dijit.xml"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
    <!-- ambient only: a camera-borne diffuse light would make one eye's shading depend on the
         other's pose in the one-pass stereo render (sim/render.py); "fill" stands in for it -->
    <headlight ambient="0.35 0.35 0.35" diffuse="0 0 0" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="board" type="2d" file="charuco_board.png"/>
    <material name="board" texture="board" emission="0.25" specular="0" shininess="0"/>
    <texture name="target" type="2d" file="aruco_target.png"/>
    <material name="target" texture="target" emission="0.25" specular="0" shininess="0"/>
    <texture name="wall" type="2d" builtin="checker" rgb1="0.55 0.5 0.45" rgb2="0.42 0.4 0.38"
             width="512" height="512" mark="random" random="0.05" markrgb="0.2 0.2 0.2"/>
    <material name="wall" texture="wall" texrepeat="8 4" specular="0"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.4 0.6 1.2" dir="0.3 -0.3 -1" directional="true" castshadow="false"
           diffuse="0.4 0.4 0.4"/>
    <light name="fill" pos="-1 0 0.3" dir="1 0 0" directional="true" castshadow="false"
           diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <!-- plane normals (+z local) face the head; local +x is the image's right-to-left... see markers.py -->
    <body name="board" mocap="true" pos="0.795 0 0.25" zaxis="-1 0 0">
      <geom name="board" type="plane" size="0.55 0.385 0.55" material="board" contype="0" conaffinity="0"/>
    </body>
    <body name="target" mocap="true" pos="0.6 0 0.25" zaxis="-1 0 0">
      <geom name="target" type="plane" size="0.045 0.045 0.045" material="target" contype="0"
            conaffinity="0"/>
    </body>
    <!-- a textured wall 3 m ahead, so pixel observations have a background; declared after
         the board and target so that it is drawn last and its hidden pixels fail the depth
         test early (on a software renderer that halves the cost of a calibration view) -->
    <body name="backdrop" pos="3.2 0 0.2" zaxis="-1 0 0">
      <geom name="wall" type="plane" size="6 6 3" material="wall" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
