<!-- Scene for the mjgoals body: lights, a visual-only floor below the body plane and a
     top-down camera. Rendering settings are tuned for CPU (llvmpipe) rendering:
     no shadow map, no multisampling. -->
<mujoco model="mjgoals_scene">
  <include file="body.xml"/>

  <statistic center="0 0.5 0" extent="5"/>

  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.95 0.95 0.95" rgb2="0.92 0.92 0.92"
             width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 10" dir="0 0 -1" castshadow="false"/>
    <geom name="floor" type="plane" size="6 5 0.1" pos="0 0.5 -0.2" material="grid"
          contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0.4 9" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>
</mujoco>
