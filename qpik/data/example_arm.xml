<!--
  qpik example arm: a small 5-DOF arm (pan, shoulder, elbow, wrist pitch, wrist yaw) with a
  one-finger gripper, written by hand as a user's MJCF would be (not from a DH table).

  Units: SI (m, kg, rad, s). At qpos0 the arm points along +x from the shoulder at z = 0.16 m.
  Link masses are those of hollow aluminium tubes with motors at the joints; `armature` is the
  reflected rotor inertia of a geared joint motor (rotor ~5e-6 kg m² x gear 100² = 0.05).
  Each arm joint has a velocity servo (`ctrl` = joint velocity [rad/s]) with kv ≈ M_jj / 5 ms
  at a typical pose (time constants 2-7 ms) and a torque limit. The gripper finger (a slide
  joint, not on the path to the end-effector site) has its own position servo and is not
  controlled by qpik.

  Use it with `qpik run --config qpik:example_arm.toml` (robot.mjcf = "qpik:example_arm.xml").
-->
<mujoco model="qpik_example_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <geom contype="0" conaffinity="0" rgba="0.75 0.77 0.8 1"/>
    <joint damping="0.02"/>
    <default class="motor">
      <geom type="cylinder" size="0.035 0.03" mass="0.4" rgba="0.2 0.2 0.25 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="pedestal" type="cylinder" fromto="0 0 0 0 0 0.1" size="0.05" rgba="0.3 0.3 0.3 1"/>
    <body name="turret" pos="0 0 0.1">
      <joint name="shoulder_pan" type="hinge" axis="0 0 1" range="-2.9 2.9" armature="0.05"/>
      <geom class="motor" pos="0 0 0.03"/>
      <body name="upper_arm" pos="0 0 0.06">
        <joint name="shoulder_lift" type="hinge" axis="0 1 0" range="-2.0 2.0" armature="0.05"/>
        <geom class="motor" quat="0.7071068 0.7071068 0 0"/>
        <geom name="upper_arm_tube" type="capsule" fromto="0.03 0 0 0.25 0 0" size="0.03" mass="1.2"/>
        <body name="forearm" pos="0.25 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" range="-2.5 2.5" armature="0.03"/>
          <geom class="motor" quat="0.7071068 0.7071068 0 0" size="0.03 0.025" mass="0.3"/>
          <geom name="forearm_tube" type="capsule" fromto="0.03 0 0 0.22 0 0" size="0.025" mass="0.8"/>
          <body name="wrist" pos="0.22 0 0">
            <joint name="wrist_pitch" type="hinge" axis="0 1 0" range="-2.0 2.0" armature="0.01"/>
            <geom name="wrist_link" type="capsule" fromto="0 0 0 0.06 0 0" size="0.02" mass="0.3"/>
            <body name="hand" pos="0.06 0 0">
              <joint name="wrist_yaw" type="hinge" axis="0 0 1" range="-2.5 2.5" armature="0.01"/>
              <geom name="palm" type="box" pos="0.03 0 0" size="0.03 0.025 0.01" mass="0.25"/>
              <site name="ee" pos="0.08 0 0" size="0.005"/>
              <body name="finger" pos="0.05 0.02 0">
                <joint name="finger_slide" type="slide" axis="0 1 0" range="-0.015 0.0"
                       armature="0.001" damping="1"/>
                <geom name="finger_pad" type="box" pos="0.02 0 0" size="0.02 0.004 0.008" mass="0.03"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="pan_servo" joint="shoulder_pan" kv="50" forcerange="-60 60"/>
    <velocity name="lift_servo" joint="shoulder_lift" kv="50" forcerange="-60 60"/>
    <velocity name="elbow_servo" joint="elbow" kv="20" forcerange="-30 30"/>
    <velocity name="wrist_pitch_servo" joint="wrist_pitch" kv="5" forcerange="-10 10"/>
    <velocity name="wrist_yaw_servo" joint="wrist_yaw" kv="5" forcerange="-10 10"/>
    <position name="finger_servo" joint="finger_slide" kp="200" kv="5"/>
  </actuator>
</mujoco>
