<!-- desk-dxl: a ~30 cm upper-body companion robot on Dynamixel X-series servos.
     Shape and mass only: joint limits and actuators are added from robot.toml by dyadbot.sim.
     Frame: x forward, y to the robot's left, z up; the origin is the centre of the base's
     underside, which stands on the table. Masses include one servo (~57 g) per joint. -->
<mujoco model="desk-dxl">
  <compiler angle="radian"/>
  <default>
    <geom rgba="0.85 0.85 0.88 1" friction="0.8 0.02 0.001"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base" type="cylinder" size="0.055 0.015" pos="0 0 0.015" mass="0.35" rgba="0.25 0.27 0.32 1"/>
      <body name="torso" pos="0 0 0.03">
        <joint name="torso_yaw" type="hinge" axis="0 0 1"/>
        <geom name="torso" type="capsule" fromto="0 0 0.02 0 0 0.13" size="0.042" mass="0.30"/>
        <geom class="visual" type="box" size="0.004 0.025 0.03" pos="0.042 0 0.08" rgba="0.2 0.6 0.9 1"/>
        <body name="neck" pos="0 0 0.15">
          <joint name="head_yaw" type="hinge" axis="0 0 1"/>
          <geom name="neck" type="capsule" fromto="0 0 0 0 0 0.03" size="0.018" mass="0.07"/>
          <body name="head_pitch_link" pos="0 0 0.035">
            <joint name="head_pitch" type="hinge" axis="0 1 0"/>
            <geom class="visual" type="sphere" size="0.012" rgba="0.3 0.3 0.3 1"/>
            <inertial pos="0 0 0" mass="0.06" diaginertia="2e-5 2e-5 2e-5"/>
            <body name="head" pos="0 0 0">
              <joint name="head_roll" type="hinge" axis="1 0 0"/>
              <geom name="head" type="sphere" size="0.055" pos="0.005 0 0.06" mass="0.16"/>
              <geom name="left_eye" class="visual" type="sphere" size="0.011" pos="0.052 0.022 0.072" rgba="0.05 0.05 0.05 1"/>
              <geom name="right_eye" class="visual" type="sphere" size="0.011" pos="0.052 -0.022 0.072" rgba="0.05 0.05 0.05 1"/>
              <body name="jaw_link" pos="0.035 0 0.03">
                <joint name="jaw" type="hinge" axis="0 1 0"/>
                <geom name="jaw" type="box" size="0.022 0.026 0.006" pos="0.012 0 -0.008" mass="0.02" rgba="0.9 0.5 0.5 1"/>
              </body>
            </body>
          </body>
        </body>
        <body name="left_shoulder" pos="0 0.078 0.13">
          <joint name="left_shoulder_pitch" type="hinge" axis="0 -1 0"/>
          <geom class="visual" type="sphere" size="0.016" rgba="0.3 0.3 0.3 1"/>
          <inertial pos="0 0 0" mass="0.06" diaginertia="2e-5 2e-5 2e-5"/>
          <body name="left_upper_arm" pos="0 0 0">
            <joint name="left_shoulder_roll" type="hinge" axis="1 0 0"/>
            <geom name="left_upper_arm" type="capsule" fromto="0 0 -0.012 0 0 -0.058" size="0.015" mass="0.08"/>
            <body name="left_forearm" pos="0 0 -0.064">
              <joint name="left_elbow" type="hinge" axis="0 -1 0"/>
              <geom name="left_forearm" type="capsule" fromto="0 0 -0.008 0 0 -0.05" size="0.013" mass="0.03"/>
              <geom name="left_hand" type="sphere" size="0.017" pos="0 0 -0.062" mass="0.01" rgba="0.95 0.75 0.3 1"/>
            </body>
          </body>
        </body>
        <body name="right_shoulder" pos="0 -0.078 0.13">
          <joint name="right_shoulder_pitch" type="hinge" axis="0 -1 0"/>
          <geom class="visual" type="sphere" size="0.016" rgba="0.3 0.3 0.3 1"/>
          <inertial pos="0 0 0" mass="0.06" diaginertia="2e-5 2e-5 2e-5"/>
          <body name="right_upper_arm" pos="0 0 0">
            <joint name="right_shoulder_roll" type="hinge" axis="-1 0 0"/>
            <geom name="right_upper_arm" type="capsule" fromto="0 0 -0.012 0 0 -0.058" size="0.015" mass="0.08"/>
            <body name="right_forearm" pos="0 0 -0.064">
              <joint name="right_elbow" type="hinge" axis="0 -1 0"/>
              <geom name="right_forearm" type="capsule" fromto="0 0 -0.008 0 0 -0.05" size="0.013" mass="0.03"/>
              <geom name="right_hand" type="sphere" size="0.017" pos="0 0 -0.062" mass="0.01" rgba="0.95 0.75 0.3 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- neighbours that touch by design but are not parent and child -->
    <exclude body1="base" body2="torso"/>
    <exclude body1="neck" body2="head"/>
    <exclude body1="neck" body2="head_pitch_link"/>
  </contact>
</mujoco>
