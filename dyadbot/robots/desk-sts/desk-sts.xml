<!-- desk-sts: an expressive tabletop critter on Feetech STS3215 servos.
     Shape and mass only: joint limits and actuators are added from robot.toml by dyadbot.sim.
     Frame: x forward, y to the robot's left, z up; the origin is the centre of the base's
     underside, which stands on the table. Masses include one servo (~55 g) per joint.
     The flippers swing forward and up about a lateral axis; the ears flap about the head's
     forward axis (positive = perked up). -->
<mujoco model="desk-sts">
  <compiler angle="radian"/>
  <default>
    <geom rgba="0.55 0.78 0.62 1" friction="0.8 0.02 0.001"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base" type="box" size="0.07 0.065 0.0175" pos="0 0 0.0175" mass="0.40" rgba="0.30 0.26 0.22 1"/>
      <body name="body" pos="0 0 0.035">
        <joint name="body_yaw" type="hinge" axis="0 0 1"/>
        <geom name="belly" type="sphere" size="0.066" pos="0 0 0.072" mass="0.35"/>
        <geom class="visual" type="sphere" size="0.045" pos="0.03 0 0.06" rgba="0.92 0.92 0.82 1"/>
        <body name="left_flipper" pos="0.0 0.07 0.085">
          <joint name="left_flipper" type="hinge" axis="0 -1 0"/>
          <geom name="left_flipper" type="box" size="0.018 0.006 0.035" pos="0 0.004 -0.04" mass="0.03" rgba="0.40 0.65 0.50 1"/>
          <inertial pos="0 0 -0.02" mass="0.07" diaginertia="3e-5 3e-5 1e-5"/>
        </body>
        <body name="right_flipper" pos="0.0 -0.07 0.085">
          <joint name="right_flipper" type="hinge" axis="0 -1 0"/>
          <geom name="right_flipper" type="box" size="0.018 0.006 0.035" pos="0 -0.004 -0.04" mass="0.03" rgba="0.40 0.65 0.50 1"/>
          <inertial pos="0 0 -0.02" mass="0.07" diaginertia="3e-5 3e-5 1e-5"/>
        </body>
        <body name="neck" pos="0 0 0.14">
          <joint name="head_pan" type="hinge" axis="0 0 1"/>
          <geom name="neck" type="capsule" fromto="0 0 0 0 0 0.02" size="0.02" mass="0.07"/>
          <body name="head_tilt_link" pos="0 0 0.03">
            <joint name="head_tilt" type="hinge" axis="0 1 0"/>
            <geom class="visual" type="sphere" size="0.012" rgba="0.3 0.3 0.3 1"/>
            <inertial pos="0 0 0" mass="0.06" diaginertia="2e-5 2e-5 2e-5"/>
            <body name="head" pos="0 0 0">
              <joint name="head_roll" type="hinge" axis="1 0 0"/>
              <geom name="head" type="sphere" size="0.058" pos="0.008 0 0.058" mass="0.15"/>
              <geom name="left_eye" class="visual" type="sphere" size="0.013" pos="0.056 0.024 0.07" rgba="0.05 0.05 0.05 1"/>
              <geom name="right_eye" class="visual" type="sphere" size="0.013" pos="0.056 -0.024 0.07" rgba="0.05 0.05 0.05 1"/>
              <geom name="beak" class="visual" type="box" size="0.012 0.018 0.006" pos="0.065 0 0.045" rgba="0.95 0.65 0.25 1"/>
              <body name="left_ear" pos="0 0.035 0.105">
                <joint name="left_ear" type="hinge" axis="1 0 0"/>
                <geom name="left_ear" type="box" size="0.014 0.005 0.026" pos="0 0.018 0.018" euler="-0.4 0 0" mass="0.06" rgba="0.40 0.65 0.50 1"/>
              </body>
              <body name="right_ear" pos="0 -0.035 0.105">
                <joint name="right_ear" type="hinge" axis="-1 0 0"/>
                <geom name="right_ear" type="box" size="0.014 0.005 0.026" pos="0 -0.018 0.018" euler="0.4 0 0" mass="0.06" rgba="0.40 0.65 0.50 1"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- neighbours that touch by design but are not parent and child -->
    <exclude body1="base" body2="body"/>
    <exclude body1="neck" body2="head"/>
    <exclude body1="neck" body2="head_tilt_link"/>
  </contact>
</mujoco>
