<!-- The body of "Know Your Body Through Intrinsic Goals" (Mannella et al. 2018):
     a fixed torso from (-1,0) to (1,0) and two planar 3-link arms (link length 1).
     Length unit = 1 link length. The body lies in the horizontal x-y plane; hinge axes
     and gravity are along z, so gravity loads no joint. Sensor sites: uniform layout,
     arc length 8*i/29 from the left hand tip (mjgoals.body.model.build_model can
     re-place them). This file, loaded as it is, is the model the default environment runs:
     contact policy "hands" (contype/conaffinity below), the body's position servo as MuJoCo
     pid actuators (ctrl = target joint angles, ctrlrange = joint range; mj_step with the
     environment's action as ctrl is the environment's physics), stiff joint limits and 30
     "user" sensors touch_NN that the touch layer fills after every environment step.
     Model card: models/README.md. -->
<mujoco model="mjgoals_body">
  <compiler angle="radian" autolimits="true"/>
  <!-- sensor="disable": MuJoCo computes no sensor; the touch_NN user sensors below hold what
       the touch layer last wrote (skipping them saves ~5% of an mj_step) -->
  <option timestep="0.002" integrator="implicitfast">
    <flag sensor="disable"/>
  </option>
  <default>
    <default class="body">
      <geom type="capsule" size="0.04" rgba="0.85 0.65 0.5 1" contype="1" conaffinity="2"
            condim="1" solref="0.004 1" solimp="0.95 0.99 0.001"/>
      <site type="sphere" group="3"/>
      <default class="link">
        <geom fromto="0 0 0 1 0 0" mass="0.1"/>
      </default>
      <default class="hand">
        <geom type="sphere" size="0.045" mass="0.01" rgba="0.75 0.45 0.35 1" contype="2"
              conaffinity="3"/>
        <site size="0.02" rgba="0.2 0.2 0.9 1" group="4"/>
      </default>
      <default class="visual">
        <!-- rendering only: a thicker, darker limb that reads at small video sizes; no mass,
             no collisions (mjgoals.body.model's contact policies leave *_visual geoms alone) -->
        <geom fromto="0 0 0 1 0 0" size="0.07" mass="0" contype="0" conaffinity="0" group="1"
              rgba="0.3 0.35 0.45 1"/>
      </default>
      <default class="sensor">
        <site size="0.09" rgba="0.5 0.5 0.5 0.6" group="2"/>
      </default>
      <!-- stiff limits: solreflimit in MuJoCo's direct form (-stiffness -damping), equal to a
           time constant of 2.5 ms (1.25 timesteps), critically damped: stiffness 1/(2.5 ms)^2,
           damping 2/(2.5 ms). The usual "0.0025 1" would be raised to 2 timesteps by MuJoCo's
           refsafe rule; the direct form is not, and leaves refsafe on for everything else.
           Stiffer than the contacts because the implicit integrator's actuator damping
           takes about a third of a limit impulse away (models/README.md, "Joint limits").
           A joint never sits more than 0.05 rad outside its range (the corner probe of
           mjgoals/body/probes.py stays below 0.03) -->
      <joint type="hinge" damping="0" armature="0.05" solreflimit="-160000 -800"
             solimplimit="0.95 0.99 0.001"/>
      <!-- The servo (models/README.md, "The servo"; mjgoals.body.model.set_servo writes the
           same): ctrl is the target angle (input="pos"), clamped to ctrlrange; the commanded
           target (data.act, one per actuator) moves toward it at most slewmax = 12 rad/s;
           force = kp (commanded target - joint angle), at most kp x 0.25 rad (forcerange);
           damping on the joint, outside that bound: kv = critical damping (dampratio 1) of
           each arm at rest, as MuJoCo computes it for a position actuator -->
      <default class="shoulder">
        <joint damping="79.291"/>
        <pid kp="6000" kv="0" slewmax="12" input="pos" ctrlrange="0 4.3982297150257104"
             forcerange="-1500 1500"/>
      </default>
      <default class="elbow">
        <joint damping="29.019"/>
        <pid kp="2500" kv="0" slewmax="12" input="pos" ctrlrange="0 3.7699111843077517"
             forcerange="-625 625"/>
      </default>
      <default class="wrist">
        <joint damping="15.943"/>
        <pid kp="1000" kv="0" slewmax="12" input="pos" ctrlrange="0 3.7699111843077517"
             forcerange="-250 250"/>
      </default>
    </default>
  </default>

  <worldbody>
    <geom name="torso" class="body" fromto="-1 0 0 1 0 0" rgba="0.7 0.55 0.45 1"/>
    <geom name="torso_visual" class="visual" fromto="-1 0 0 1 0 0" size="0.08" mass="0"
          contype="0" conaffinity="0" group="1" rgba="0.3 0.35 0.45 1"/>
    <site name="sensor_11" class="sensor" pos="-0.9655172413793105 0 0"/>
    <site name="sensor_12" class="sensor" pos="-0.68965517241379315 0 0"/>
    <site name="sensor_13" class="sensor" pos="-0.4137931034482758 0 0"/>
    <site name="sensor_14" class="sensor" pos="-0.13793103448275845 0 0"/>
    <site name="sensor_15" class="sensor" pos="0.1379310344827589 0 0"/>
    <site name="sensor_16" class="sensor" pos="0.4137931034482758 0 0"/>
    <site name="sensor_17" class="sensor" pos="0.68965517241379271 0 0"/>
    <site name="sensor_18" class="sensor" pos="0.9655172413793105 0 0"/>
    <body name="left_upper" childclass="body" pos="-1 0 0" quat="0 0 0 1">
      <joint name="left_shoulder" class="shoulder" axis="0 0 -1" range="0 4.3982297150257104"/>
      <geom name="left_upper_link" class="link"/>
      <geom name="left_upper_visual" class="visual"/>
      <site name="sensor_08" class="sensor" pos="0.7931034482758621 0 0"/>
      <site name="sensor_09" class="sensor" pos="0.51724137931034475 0 0"/>
      <site name="sensor_10" class="sensor" pos="0.2413793103448274 0 0"/>
      <body name="left_middle" pos="1 0 0">
        <joint name="left_elbow" class="elbow" axis="0 0 -1" range="0 3.7699111843077517"/>
        <geom name="left_middle_link" class="link"/>
        <geom name="left_middle_visual" class="visual"/>
        <site name="sensor_04" class="sensor" pos="0.89655172413793105 0 0"/>
        <site name="sensor_05" class="sensor" pos="0.6206896551724137 0 0"/>
        <site name="sensor_06" class="sensor" pos="0.34482758620689657 0 0"/>
        <site name="sensor_07" class="sensor" pos="0.068965517241379226 0 0"/>
        <body name="left_distal" pos="1 0 0">
          <joint name="left_wrist" class="wrist" axis="0 0 -1" range="0 3.7699111843077517"/>
          <geom name="left_distal_link" class="link"/>
          <geom name="left_distal_visual" class="visual"/>
          <geom name="left_hand" class="hand" pos="1 0 0"/>
          <site name="left_hand" class="hand" pos="1 0 0"/>
          <site name="sensor_00" class="sensor" pos="1 0 0"/>
          <site name="sensor_01" class="sensor" pos="0.72413793103448276 0 0"/>
          <site name="sensor_02" class="sensor" pos="0.44827586206896552 0 0"/>
          <site name="sensor_03" class="sensor" pos="0.17241379310344829 0 0"/>
        </body>
      </body>
    </body>
    <body name="right_upper" childclass="body" pos="1 0 0">
      <joint name="right_shoulder" class="shoulder" axis="0 0 1" range="0 4.3982297150257104"/>
      <geom name="right_upper_link" class="link"/>
      <geom name="right_upper_visual" class="visual"/>
      <site name="sensor_19" class="sensor" pos="0.2413793103448274 0 0"/>
      <site name="sensor_20" class="sensor" pos="0.5172413793103452 0 0"/>
      <site name="sensor_21" class="sensor" pos="0.7931034482758621 0 0"/>
      <body name="right_middle" pos="1 0 0">
        <joint name="right_elbow" class="elbow" axis="0 0 1" range="0 3.7699111843077517"/>
        <geom name="right_middle_link" class="link"/>
        <geom name="right_middle_visual" class="visual"/>
        <site name="sensor_22" class="sensor" pos="0.068965517241379004 0 0"/>
        <site name="sensor_23" class="sensor" pos="0.3448275862068968 0 0"/>
        <site name="sensor_24" class="sensor" pos="0.6206896551724137 0 0"/>
        <site name="sensor_25" class="sensor" pos="0.89655172413793061 0 0"/>
        <body name="right_distal" pos="1 0 0">
          <joint name="right_wrist" class="wrist" axis="0 0 1" range="0 3.7699111843077517"/>
          <geom name="right_distal_link" class="link"/>
          <geom name="right_distal_visual" class="visual"/>
          <geom name="right_hand" class="hand" pos="1 0 0"/>
          <site name="right_hand" class="hand" pos="1 0 0"/>
          <site name="sensor_26" class="sensor" pos="0.1724137931034484 0 0"/>
          <site name="sensor_27" class="sensor" pos="0.4482758620689653 0 0"/>
          <site name="sensor_28" class="sensor" pos="0.7241379310344831 0 0"/>
          <site name="sensor_29" class="sensor" pos="1 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="world" body2="left_upper"/>
    <exclude body1="world" body2="right_upper"/>
  </contact>

  <actuator>
    <pid name="left_shoulder" class="shoulder" joint="left_shoulder"/>
    <pid name="left_elbow" class="elbow" joint="left_elbow"/>
    <pid name="left_wrist" class="wrist" joint="left_wrist"/>
    <pid name="right_shoulder" class="shoulder" joint="right_shoulder"/>
    <pid name="right_elbow" class="elbow" joint="right_elbow"/>
    <pid name="right_wrist" class="wrist" joint="right_wrist"/>
  </actuator>

  <!-- touch: filled by the touch layer (mjgoals.body.touch) after each env step -->
  <sensor>
    <user name="touch_00" objtype="site" objname="sensor_00" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_01" objtype="site" objname="sensor_01" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_02" objtype="site" objname="sensor_02" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_03" objtype="site" objname="sensor_03" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_04" objtype="site" objname="sensor_04" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_05" objtype="site" objname="sensor_05" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_06" objtype="site" objname="sensor_06" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_07" objtype="site" objname="sensor_07" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_08" objtype="site" objname="sensor_08" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_09" objtype="site" objname="sensor_09" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_10" objtype="site" objname="sensor_10" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_11" objtype="site" objname="sensor_11" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_12" objtype="site" objname="sensor_12" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_13" objtype="site" objname="sensor_13" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_14" objtype="site" objname="sensor_14" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_15" objtype="site" objname="sensor_15" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_16" objtype="site" objname="sensor_16" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_17" objtype="site" objname="sensor_17" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_18" objtype="site" objname="sensor_18" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_19" objtype="site" objname="sensor_19" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_20" objtype="site" objname="sensor_20" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_21" objtype="site" objname="sensor_21" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_22" objtype="site" objname="sensor_22" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_23" objtype="site" objname="sensor_23" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_24" objtype="site" objname="sensor_24" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_25" objtype="site" objname="sensor_25" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_26" objtype="site" objname="sensor_26" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_27" objtype="site" objname="sensor_27" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_28" objtype="site" objname="sensor_28" dim="1" datatype="positive" needstage="pos"/>
    <user name="touch_29" objtype="site" objname="sensor_29" dim="1" datatype="positive" needstage="pos"/>
  </sensor>
</mujoco>
