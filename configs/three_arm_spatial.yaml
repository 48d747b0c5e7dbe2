# Three UR5 arms (URDF from example-robot-data) with their bases on a circle of
# radius 0.5 m, 120 degrees apart, each facing the centre, holding one rigid
# disc (3 kg, radius 0.17 m, 0.02 m thick) with weld grasps on its rim.  Each arm
# sees its grasp where the arms of ur5_pair_rigid see theirs (0.35 m ahead,
# 0.35 m up), so they share the IK seed.  Spatial task: d = 6, three welds give
# c = 18 grasp components, W_s is 6 x 18 and k = c - d = 12 internal directions:
# squeeze_1_2, squeeze_1_3, squeeze_2_3 (pairwise, positive compresses) and
# internal_1 .. internal_9 (an orthonormal completion of null(G), no physical
# names, so demand zero there).  SI units.
# The plant differs from the model (plant.mismatch below: the disc 10 % heavier,
# each grasp 2-3 mm off), so the open-loop internal wrench and the pose error
# show it.  Measured, full 1.2 s run (5 cm lift, 0.1 rad turn in 1 s): pose
# error max 6.5e-4 m (x) and 4.2e-4 rad (rx) (3.5e-6 m and 7.7e-6 rad with the
# plant equal to the model, whose x, y, rx, ry errors were 3e-17: round-off),
# internal wrench within 0.8 N of the demand, every joint's torque spanning at
# least 6.9e-3 N m (the wrists' last joints; 5e-7 N m before), peak torque 19 %
# of the UR5 limits, every QP tick optimal.
name: three_arm_spatial
task: spatial
gravity: [0.0, 0.0, -9.81]
arms:
  - name: arm1
    base: {position: [0.5, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
    urdf: &ur5 {package: example-robot-data, path: robots/ur_description/urdf/ur5_robot.urdf}
    grasp_frame: tool0
    ik: &ik
      method: newton
      elbow: positive          # elbow_joint (index 2) > 0: elbow up
      elbow_joint: 2
      q_init: [-0.42, -1.92, 2.032, -0.112, 1.151, -1.571]
  - name: arm2
    base: {position: [-0.25, 0.4330127018922193, 0.0], rpy: [0.0, 0.0, -1.0471975511965976]}
    urdf: *ur5
    grasp_frame: tool0
    ik: *ik
  - name: arm3
    base: {position: [-0.25, -0.4330127018922193, 0.0], rpy: [0.0, 0.0, 1.0471975511965976]}
    urdf: *ur5
    grasp_frame: tool0
    ik: *ik
object:
  type: rigid
  mass: 3.0
  com: [0.0, 0.0, 0.0]
  # Solid disc: I_zz = m r^2 / 2, I_xx = I_yy = m r^2 / 4 + m h^2 / 12.
  inertia: [[0.0218, 0.0, 0.0], [0.0, 0.0218, 0.0], [0.0, 0.0, 0.04335]]
grasps:
  # Tool z axis points from the rim towards the centre (rpy: yaw = angle + pi).
  - {arm: arm1, type: weld, position: [0.15, 0.0, 0.0], rpy: [0.0, 1.5707963267948966, 3.141592653589793]}
  - {arm: arm2, type: weld, position: [-0.075, 0.12990381056766578, 0.0], rpy: [0.0, 1.5707963267948966, -1.0471975511965976]}
  - {arm: arm3, type: weld, position: [-0.075, -0.12990381056766578, 0.0], rpy: [0.0, 1.5707963267948966, 1.0471975511965976]}
nominal:
  position: [0.0, 0.0, 0.35]
  rpy: [0.0, 0.0, 0.0]
controller:
  rate: 1000.0
  gains: {kp: 400.0, kd: 40.0}          # object-space PD [1/s^2, 1/s]
  distribution: {solver: proxqp, tau_limit: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0,
                                             150.0, 150.0, 150.0, 28.0, 28.0, 28.0,
                                             150.0, 150.0, 150.0, 28.0, 28.0, 28.0]}
  # squeeze_1_2, squeeze_1_3, squeeze_2_3 [N], then internal_1 .. internal_9 (zero)
  internal_demand: [20.0, 20.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
reference: {type: minimum_jerk, goal: [0.0, 0.0, 0.05, 0.0, 0.0, 0.1], start: 0.0, duration: 1.0}
plant:
  # The plant differs from the model: the disc 10 % heavier, the grasps 2-3 mm
  # off (R_p axes [m]) in different directions.
  mismatch: {mass_scale: 1.1, grasp_offsets: [[0.0, 0.003, 0.0], [0.0, -0.003, 0.002],
                                              [0.002, 0.0, -0.003]]}
run: {duration: 1.2}
