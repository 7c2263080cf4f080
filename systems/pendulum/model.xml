<!-- Pendulum of Zhong & Leonard (2020): a uniform rod, m = 1, l = 1, pivot at one
     end (I_pivot = m l^2 / 3), g = 10. State [phi, phidot], phi = 0 upright;
     the hinge turns about -y (towards the viewer), so positive phi moves the tip
     to the left in the image. No damping, friction, limits or contacts. -->
<mujoco model="pendulum">
  <compiler angle="radian" inertiafromgeom="false"/>
  <!-- 10 RK4 substeps of 5 ms make one 0.05 s frame. -->
  <option timestep="0.005" integrator="RK4" gravity="0 0 -10">
    <flag contact="disable" constraint="disable" energy="enable"/>
  </option>
  <statistic center="0 0 0" extent="2.2"/>
  <visual>
    <!-- Drawn 4x larger and box-filtered to 32 x 32 (SystemSpec supersample). -->
    <global offwidth="128" offheight="128"/>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="4" numquads="1"/>
    <headlight active="1" ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <worldbody>
    <!-- Orthographic: fovy is the view height in metres (+-2.2 m around the pivot). -->
    <camera name="front" pos="0 -5 0" xyaxes="1 0 0 0 0 1" projection="orthographic" fovy="4.4"/>
    <body name="rod" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
      <!-- I_com about the hinge axis = m l^2 / 12, so I_pivot = 1/12 + 1/4 = 1/3. -->
      <inertial pos="0 0 0.5" mass="1" diaginertia="0.0833333333333333 0.0833333333333333 0.001"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 1" size="0.1" rgba="1 1 1 1"
            group="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-30 30"/>
  </actuator>
</mujoco>
