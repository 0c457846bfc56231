<!-- Differential-drive robot for mjnav.
     Wheel radius 0.08 m and wheelbase 0.42 m (paper Sec. 3). The body origin sits on
     the wheel axle. A 9.4 kg chassis (shell, low battery, LiDAR), two 0.6 kg drive
     wheels (sphere collision, cylinder look) on hinge joints driven by velocity
     actuators (kv 6, 6 N.m torque limit, geared-motor armature), and two frictionless
     ball casters front and rear, 2 mm clear of flat ground, that catch pitching.
     The casters have priority 1 so that their condim 1 (no friction) wins over the
     terrain's condim 3 in their contacts. LiDAR rangefinder sites are added in code
     (mjnav/robot.py), because dm_control's parser rejects <replicate>. -->
<mujoco model="robot">
  <default>
    <default class="robot">
      <geom contype="1" conaffinity="0" group="2"/>
      <default class="wheel">
        <!-- Collision: a sphere of the wheel radius, whose single contact point under the
             axle stays smooth on heightfields; the tyre's look is a visual-only cylinder. -->
        <geom type="sphere" size="0.08" friction="1.2 0.01 0.001" rgba="0.1 0.1 0.1 0" mass="0.6"
              condim="3"/>
        <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.01"/>
      </default>
      <default class="wheel_visual">
        <geom type="cylinder" size="0.08 0.02" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1" mass="0"
              group="1"/>
      </default>
      <default class="caster">
        <geom type="sphere" size="0.03" condim="1" priority="1" friction="0 0 0" rgba="0.6 0.6 0.6 1" mass="0.1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="chassis" childclass="robot">
      <geom name="chassis" type="box" size="0.22 0.15 0.05" pos="0 0 0.05" mass="3.5"
            rgba="0.85 0.45 0.1 1"/>
      <!-- The battery hangs low between the wheels, putting the centre of mass on the
           axle so that wheel torque does not rock the chassis onto its casters. -->
      <geom name="battery" type="box" size="0.1 0.1 0.015" pos="0 0 -0.01" mass="5.5"
            rgba="0.2 0.2 0.25 1"/>
      <geom name="lidar_mount" type="cylinder" size="0.05 0.06" pos="0 0 0.16" mass="0.4"
            rgba="0.2 0.2 0.2 1"/>
      <geom name="caster_front" class="caster" pos="0.2 0 -0.048"/>
      <geom name="caster_rear" class="caster" pos="-0.2 0 -0.048"/>
      <site name="lidar" pos="0 0 0.22" size="0.01" group="4"/>
      <camera name="chase" mode="fixed" pos="-2.0 0 1.1" xyaxes="0 -1 0 0.5 0 0.87" fovy="60"/>
      <!-- The tyres' look hangs on the chassis, not the spinning wheel bodies: a plain
           cylinder looks the same either way, and rangefinders skip their own body's
           geoms, so the LiDAR does not test these two rays-near cylinders 360 times. -->
      <geom name="left_wheel_visual" class="wheel_visual" pos="0 0.21 0" quat="0.7071068 0.7071068 0 0"/>
      <geom name="right_wheel_visual" class="wheel_visual" pos="0 -0.21 0" quat="0.7071068 0.7071068 0 0"/>
      <body name="left_wheel" pos="0 0.21 0">
        <joint name="left_wheel" class="wheel"/>
        <geom name="left_wheel" class="wheel"/>
      </body>
      <body name="right_wheel" pos="0 -0.21 0">
        <joint name="right_wheel" class="wheel"/>
        <geom name="right_wheel" class="wheel"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="left_wheel" joint="left_wheel" kv="6" ctrlrange="-20 20" forcerange="-6 6"/>
    <velocity name="right_wheel" joint="right_wheel" kv="6" ctrlrange="-20 20" forcerange="-6 6"/>
  </actuator>
</mujoco>
