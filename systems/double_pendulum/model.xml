<!-- Example system (docs/systems.md): a double pendulum, two uniform rods
     hanging from a pivot, a torque at each hinge. Upper rod 1.0 m, 1.0 kg;
     lower rod 0.7 m, 0.5 kg (I_com = m l^2 / 12 each), g = 9.8. State
     [phi1, phi2, phi1dot, phi2dot], phi1 = 0 hanging down, phi2 relative to
     the upper rod; both hinges turn about -y (towards the viewer), so
     positive angles turn counter-clockwise in the image. No damping,
     friction, limits or contacts. -->
<mujoco model="double_pendulum">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable" constraint="disable" energy="enable"/>
  </option>
  <statistic center="0 0 0" extent="2"/>
  <visual>
    <global offwidth="64" offheight="64"/>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="4" numquads="1"/>
    <headlight active="1" ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <worldbody>
    <!-- A 4 m square view centred on the pivot: the rods reach 1.7 m. -->
    <camera name="front" pos="0 -5 0" xyaxes="1 0 0 0 0 1" projection="orthographic" fovy="4"/>
    <body name="upper" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
      <inertial pos="0 0 -0.5" mass="1" diaginertia="0.0833333333333333 0.0833333333333333 0.001"/>
      <!-- 1 m x 0.16 m (about 2.6 px wide at 64 px per 4 m). Group 1 = red channel. -->
      <geom name="upper" type="box" pos="0 0 -0.5" size="0.08 0.01 0.5" rgba="1 0 0 1"
            group="1" contype="0" conaffinity="0"/>
      <body name="lower" pos="0 0 -1">
        <joint name="elbow" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
        <inertial pos="0 0 -0.35" mass="0.5" diaginertia="0.0204166666666667 0.0204166666666667 0.001"/>
        <!-- Group 2 = green channel; half transparent and nearer the camera,
             so one render pass keeps both colours where the rods overlap. -->
        <geom name="lower" type="box" pos="0 -0.05 -0.35" size="0.08 0.01 0.35" rgba="0 1 0 0.5"
              group="2" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder_torque" joint="shoulder" gear="1" ctrllimited="true" ctrlrange="-20 20"/>
    <motor name="elbow_torque" joint="elbow" gear="1" ctrllimited="true" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
