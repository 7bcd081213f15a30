<!-- A hinged link driven by a torque motor: the truth of config/mujoco_pendulum.yaml.
     The controller's nominal model (the YAML's mu, G) is a thin rod, I = m l^2 / 3 and
     gravity torque m g l/2 sin(x1); this model differs as a real one would: the inertia
     comes from the capsule's geometry (radius included) with a tip mass, and the hinge
     has damping and armature (rotor inertia) the nominal model lacks. -->
<mujoco model="pendulum">
  <compiler angle="radian" inertiafromgeom="true"/>
  <!-- RK4 at 0.25 ms: four MuJoCo steps per 1 ms control period (dt_s) -->
  <option timestep="0.00025" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1"/>
  </default>
  <worldbody>
    <body name="link" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.02" armature="0.004"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.02" mass="0.8"/>
      <geom name="tip" type="sphere" pos="0 0 -0.5" size="0.04" mass="0.2"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
