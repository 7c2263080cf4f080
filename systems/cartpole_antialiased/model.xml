<!-- Fully actuated CartPole of Zhong & Leonard (2020): cart 0.2 kg on a frictionless
     rail; pole a uniform rod of 0.5 kg and half-length 0.7 (I_com = m (2l)^2 / 12),
     g = 9.8. State [r, phi, rdot, phidot], phi = 0 upright; the hinge turns about
     +y (away from the viewer), so positive phi tips the pole toward +r (right).
     u = [cart force, hinge input]; the hinge torque is 0.35 u[1] as in the
     reference environment. No damping, friction, limits or contacts. -->
<mujoco model="cartpole">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable" constraint="disable" energy="enable"/>
  </option>
  <statistic center="0 0 0" extent="2.4"/>
  <visual>
    <global offwidth="256" offheight="256"/>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="4" numquads="1"/>
    <headlight active="1" ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <worldbody>
    <!-- 4.8 m square view, cart centred vertically. -->
    <camera name="front" pos="0 -5 0" xyaxes="1 0 0 0 0 1" projection="orthographic" fovy="4.8"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="0.01 0.01 0.01"/>
      <!-- 0.675 m x 0.45 m: about 9 x 6 px at 64 px per 4.8 m. Group 1 = red channel. -->
      <geom name="cart" type="box" size="0.3375 0.01 0.225" rgba="1 0 0 1"
            group="1" contype="0" conaffinity="0"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" limited="false" damping="0" armature="0" frictionloss="0"/>
        <!-- I_com = 0.5 * 1.4^2 / 12 about the hinge axis. -->
        <inertial pos="0 0 0.7" mass="0.5" diaginertia="0.0816666666666667 0.0816666666666667 0.001"/>
        <!-- 2l = 1.4 m long, 0.225 m (about 3 px) wide. Group 2 = green channel.
             Half transparent and nearer the camera than the cart, so one render
             pass keeps both colours where they overlap (src/sim/render.rs). -->
        <geom name="pole" type="box" pos="0 -0.05 0.7" size="0.1125 0.01 0.7" rgba="0 1 0 0.5"
              group="2" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1" ctrllimited="true" ctrlrange="-30 30"/>
    <motor name="hinge_input" joint="hinge" gear="0.35" ctrllimited="true" ctrlrange="-30 30"/>
  </actuator>
</mujoco>
