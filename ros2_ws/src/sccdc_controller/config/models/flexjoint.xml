<!-- A flexible joint: a link and a motor rotor on one axis, coupled by a fixed tendon of
     stiffness K (torque K (q_motor - q_link) on the link, the opposite on the rotor): the
     truth of config/mujoco_flexjoint.yaml. The nominal model (Spong's, the YAML's mu and G)
     takes I = 0.05, J = 0.02, MgL = 0.5; here the link's inertia and gravity torque come
     from its geometry (a rod with a tip mass: I about 0.047, MgL about 0.54), and both
     joints have damping, the rotor armature, none of which the nominal model has. -->
<mujoco model="flexjoint">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.00025" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="link_body" pos="0 0 0">
      <joint name="link" type="hinge" axis="0 1 0" damping="0.005"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 -1.0" size="0.01" mass="0.05" rgba="0.2 0.4 0.8 1"/>
      <geom name="tip" type="sphere" pos="0 0 -1.0" size="0.03" mass="0.03" rgba="0.2 0.4 0.8 1"/>
    </body>
    <body name="rotor_body" pos="0 0.1 0">
      <joint name="motor" type="hinge" axis="0 1 0" damping="0.01" armature="0.002"/>
      <geom name="rotor" type="cylinder" fromto="0 -0.05 0 0 0.05 0" size="0.2" mass="1.0" rgba="0.8 0.4 0.2 1"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="spring" stiffness="5.0" springlength="0">
      <joint joint="link" coef="1"/>
      <joint joint="motor" coef="-1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="torque" joint="motor" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
