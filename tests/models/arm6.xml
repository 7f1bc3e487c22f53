<!-- A 6R test arm (armature = (J_m + J_r) n^2 and damping = f_v n^2 of the UR5 drive, Tables 3-4)
      that is not a UR geometry (tests/test_robot_file.py): shoulder offset,
     an offset wrist (no closed-form IK), body frames not aligned with DH frames, full
     inertia tensors and a welded (joint-less) child body. SI units. -->
<mujoco model="arm6">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" armature="1.95" damping="0.66"/>
    <geom type="capsule" size="0.03" mass="0" contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="l1" pos="0 0 0.30">
      <joint name="j1" axis="0 0 1" range="-3.1 3.1"/>
      <inertial pos="0.01 0.02 0.05" mass="4.0" fullinertia="0.030 0.025 0.020 0.001 -0.002 0.0015"/>
      <body name="l2" pos="0.10 0.05 0.12" euler="0 0 0.7853981633974483">
        <joint name="j2" axis="1 1 0"/>
        <inertial pos="0.0 0.0 0.30" mass="7.5" fullinertia="0.25 0.24 0.02 0.0 0.003 0.001"/>
        <body name="l3" pos="0.0 -0.02 0.60" euler="0 0 -0.7853981633974483">
          <joint name="j3" axis="0 1 0"/>
          <inertial pos="0.15 0.0 0.03" mass="3.0" fullinertia="0.004 0.05 0.05 0.0 0.002 0.0"/>
          <body name="l3_motor" pos="0.05 0 0.06">
            <inertial pos="0 0 0" mass="0.8" diaginertia="0.001 0.001 0.0008"/>
          </body>
          <body name="l4" pos="0.15 0 0.08" euler="0.2 0 0">
            <joint name="j4" axis="1 0 0" armature="0.39" damping="0.34"/>
            <inertial pos="0.12 0.0 0.0" mass="1.6" fullinertia="0.002 0.006 0.006 0.0 0.0 0.0002"/>
            <body name="l5" pos="0.25 0 0">
              <joint name="j5" axis="0 1 0" armature="0.39" damping="0.34"/>
              <inertial pos="0.02 0.0 0.0" mass="1.1" fullinertia="0.0012 0.0011 0.0010 0.0 0.0 0.0"/>
              <body name="l6" pos="0.09 0.03 0">
                <joint name="j6" axis="1 0 0" armature="0.39" damping="0.34"/>
                <inertial pos="0.03 0 0.005" mass="0.4" fullinertia="0.0003 0.0004 0.0004 0 0 0"/>
                <site name="tool" pos="0.10 0.02 0" euler="0 1.5707963267948966 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" gear="1"/> <motor joint="j2" gear="1"/> <motor joint="j3" gear="1"/>
    <motor joint="j4" gear="1"/> <motor joint="j5" gear="1"/> <motor joint="j6" gear="1"/>
  </actuator>
</mujoco>
