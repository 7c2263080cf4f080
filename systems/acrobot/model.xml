<!-- Fully actuated Acrobot of Zhong & Leonard (2020): two links, m = 1, l = 1,
     centre of mass at 0.5, I_com = 1 each, g = 9.8. State [phi1, phi2, phi1dot,
     phi2dot], phi1 = 0 hanging down, phi2 relative to link 1; both hinges turn
     about -y (towards the viewer), so positive angles turn counter-clockwise in
     the image. u = real torques at the shoulder and the elbow. No damping,
     friction, limits or contacts. -->
<mujoco model="acrobot">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable" constraint="disable" energy="enable"/>
  </option>
  <statistic center="0 0 0" extent="2.2"/>
  <visual>
    <global offwidth="64" offheight="64"/>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="4" numquads="1"/>
    <headlight active="1" ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <worldbody>
    <camera name="front" pos="0 -5 0" xyaxes="1 0 0 0 0 1" projection="orthographic" fovy="4.4"/>
    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
      <inertial pos="0 0 -0.5" mass="1" diaginertia="1 1 1"/>
      <!-- 1 m x 0.2 m. Group 1 = red channel. -->
      <geom name="link1" type="box" pos="0 0 -0.5" size="0.1 0.01 0.5" rgba="1 0 0 1"
            group="1" contype="0" conaffinity="0"/>
      <body name="link2" pos="0 0 -1">
        <joint name="elbow" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="1 1 1"/>
        <!-- Group 2 = green channel. Half transparent and nearer the camera than
             link 1, so one render pass keeps both colours where they overlap
             (src/sim/render.rs). -->
        <geom name="link2" type="box" pos="0 -0.05 -0.5" size="0.1 0.01 0.5" rgba="0 1 0 0.5"
              group="2" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder_torque" joint="shoulder" gear="1" ctrllimited="true" ctrlrange="-30 30"/>
    <motor name="elbow_torque" joint="elbow" gear="1" ctrllimited="true" ctrlrange="-30 30"/>
  </actuator>
</mujoco>
