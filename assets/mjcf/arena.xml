<!-- Base arena for mjnav: options, lights, cameras and materials. Terrain,
     walls, obstacles, debris and moving obstacles are added in code from the tier
     spec (mjnav/arena.py), with a fixed number of slots per tier so one compiled
     model serves every episode of the tier. -->
<mujoco model="arena">
  <compiler angle="radian"/>
  <option integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <map znear="0.01" zfar="80"/>
    <quality shadowsize="2048"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.15 0.2 0.3"
             width="64" height="64"/>
    <material name="wall" rgba="0.55 0.55 0.6 1"/>
    <material name="obstacle" rgba="0.35 0.45 0.75 1"/>
    <material name="mover" rgba="0.85 0.2 0.2 1"/>
    <material name="rock" rgba="0.45 0.4 0.35 1"/>
    <material name="goal" rgba="0.1 0.9 0.2 0.6"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 12" dir="0 0 -1" directional="true" diffuse="0.6 0.6 0.6"
           castshadow="false"/>
    <camera name="top" pos="0 0 27" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>
</mujoco>
