<!--
  UR5e-class arm with a flange force actuator, electric spindle and sanding disc.

  Kinematics: Universal Robots UR5e DH parameters (d1=0.1625, a2=-0.425, a3=-0.3922,
  d4=0.1333, d5=0.0997, d6=0.0996 m; alpha = pi/2, 0, 0, pi/2, -pi/2, 0). Each link body frame
  is the DH frame i-1 turned by its joint about z, so the chain is exact DH.
  Link masses and centres of mass: UR's published dynamics parameters for the UR5e
  (3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg; CoMs given in the DH frames, transformed here).
  Rotational inertias are not published; they are solid-cylinder estimates of each link.
  Joint limits: +-2 pi (elbow +-pi); velocity limit 180 deg/s on every joint (custom numeric
  joint_velocity_limit); torque limits 150 N m (base, shoulder, elbow) and 28 N m (wrists).
  Armature: reflected rotor inertia of a 1:101 harmonic drive, an estimate.

  Tool (grindcell's own design): a pneumatic force actuator on the flange, a prismatic
  carriage along the flange z axis with 25 mm stroke (0 = retracted, hard stops with a stiff
  solreflimit), a return spring (300 N/m, preloaded), the actuator force behind a
  first-order lag (dyntype filter, 30 ms, a pneumatic valve and volume) whose gain is 0.96
  (a valve calibration error the controller does not know, so the closed loop has work to
  do) and 0.5 N of seal friction; a force sensor at
  the spindle mount; an electric spindle whose axis is tilted 34 deg from the actuator axis
  (paper 4.2: the disc is held at 34 deg to the surface when the actuator axis is along the
  surface normal); a 50 mm sanding disc on a compliant pad, spinning on the spindle hinge.
  Time step 1 ms: the plant runs at 1 kHz, two steps per 500 Hz control step (the cell scene
  sets it from cell.scene.SceneConfig.timestep_s); the end stops' solreflimit of 2 ms is the
  stiffest MuJoCo allows at that step (twice the time step).
  The disc collides only through the explicit contact pair the cell scene adds; a touch
  sensor sums the normal contact force on it (the simulated contact force, for removal).
-->
<mujoco model="ur5e_grinder">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <geom contype="0" conaffinity="0" density="0" rgba="0.7 0.72 0.75 1"/>
    <default class="size3">
      <joint type="hinge" axis="0 0 1" range="-6.283185307179586 6.283185307179586"
             armature="0.1" damping="2" actuatorfrcrange="-150 150"/>
      <motor ctrlrange="-150 150"/>
    </default>
    <default class="size1">
      <joint type="hinge" axis="0 0 1" range="-6.283185307179586 6.283185307179586"
             armature="0.03" damping="0.5" actuatorfrcrange="-28 28"/>
      <motor ctrlrange="-28 28"/>
    </default>
  </default>

  <custom>
    <numeric name="joint_velocity_limit" data="3.14159 3.14159 3.14159 3.14159 3.14159 3.14159"/>
  </custom>

  <worldbody>
    <body name="base_link">
      <inertial pos="0 0 0.03" mass="4.0" diaginertia="0.0044 0.0044 0.0072"/>
      <geom type="cylinder" size="0.075 0.04" pos="0 0 0.04"/>
      <body name="shoulder_link">
        <joint name="shoulder_pan" class="size3"/>
        <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0101 0.0101 0.0068"/>
        <geom type="cylinder" size="0.06 0.07" pos="0 0 0.12"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.7071067811865476 0.7071067811865476 0 0">
          <joint name="shoulder_lift" class="size3"/>
          <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0118 0.1272 0.1272"/>
          <geom type="capsule" size="0.054" fromto="0 0 0.138 -0.425 0 0.138"/>
          <body name="forearm_link" pos="-0.425 0 0">
            <joint name="elbow" class="size3" range="-3.141592653589793 3.141592653589793"/>
            <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.0023 0.0376 0.0376"/>
            <geom type="capsule" size="0.04" fromto="0 0 0.007 -0.3922 0 0.007"/>
            <body name="wrist_1_link" pos="-0.3922 0 0">
              <joint name="wrist_1" class="size1"/>
              <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.0021 0.0021 0.0014"/>
              <geom type="cylinder" size="0.045 0.05" pos="0 0 0.1333"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.7071067811865476 0.7071067811865476 0 0">
                <joint name="wrist_2" class="size1"/>
                <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.0020 0.0020 0.0013"/>
                <geom type="cylinder" size="0.045 0.05" pos="0 0 0.0997"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="-0.7071067811865476 0.7071067811865476 0 0">
                  <joint name="wrist_3" class="size1"/>
                  <inertial pos="0 0 0.098441" mass="0.365" diaginertia="0.0002 0.0002 0.0003"/>
                  <geom type="cylinder" size="0.038 0.01" pos="0 0 0.0896"/>
                  <site name="flange" pos="0 0 0.0996"/>
                  <body name="fca_housing" pos="0 0 0.0996">
                    <inertial pos="0 0 0.045" mass="1.2" diaginertia="0.0016 0.0016 0.0015"/>
                    <geom type="cylinder" size="0.05 0.045" pos="0 0 0.045" rgba="0.2 0.4 0.8 1"/>
                    <body name="fca_carriage" pos="0 0 0.09">
                      <joint name="fca_stroke" type="slide" axis="0 0 1" range="0 0.025"
                             stiffness="300" springref="-0.005" damping="5" frictionloss="0.5" armature="0.05"
                             solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
                      <inertial pos="0 0 0.01" mass="0.4" diaginertia="0.0004 0.0004 0.0005"/>
                      <geom type="cylinder" size="0.045 0.01" pos="0 0 0.01" rgba="0.2 0.4 0.8 1"/>
                      <body name="spindle" pos="0 0 0.03" quat="0.9563047559630354 0 0.2923717047227367 0">
                        <site name="ft_sensor"/>
                        <inertial pos="0 0 0.06" mass="1.3" diaginertia="0.0020 0.0020 0.0008"/>
                        <geom type="cylinder" size="0.035 0.06" pos="0 0 0.06" rgba="0.3 0.3 0.3 1"/>
                        <site name="tcp" pos="-0.025 0 0.133" quat="0 -0.2923717047227367 0 0.9563047559630354"/>
                        <body name="disc" pos="0 0 0.127">
                          <joint name="spindle_rotor" type="hinge" axis="0 0 1" damping="0.002" armature="0.0005"/>
                          <inertial pos="0 0 0" mass="0.1" diaginertia="0.00002 0.00002 0.00003"/>
                          <geom name="disc" type="cylinder" size="0.025 0.003" rgba="0.8 0.6 0.3 1"/>
                          <site name="disc_touch_zone" type="cylinder" size="0.04 0.02" rgba="0 0 0 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_pan" joint="shoulder_pan" class="size3"/>
    <motor name="shoulder_lift" joint="shoulder_lift" class="size3"/>
    <motor name="elbow" joint="elbow" class="size3"/>
    <motor name="wrist_1" joint="wrist_1" class="size1"/>
    <motor name="wrist_2" joint="wrist_2" class="size1"/>
    <motor name="wrist_3" joint="wrist_3" class="size1"/>
    <general name="fca" joint="fca_stroke" dyntype="filter" dynprm="0.03" gainprm="0.96"
             ctrlrange="-20 120"/>
    <motor name="spindle_motor" joint="spindle_rotor" ctrlrange="-3 3"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft_sensor"/>
    <touch name="disc_touch" site="disc_touch_zone"/>
    <torque name="ft_torque" site="ft_sensor"/>
    <jointpos name="fca_stroke" joint="fca_stroke"/>
    <jointvel name="spindle_speed" joint="spindle_rotor"/>
  </sensor>
</mujoco>
