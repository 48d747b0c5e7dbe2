# Two UR5 arms (URDF from example-robot-data) facing each other across 1 m,
# holding a rigid aluminium box (0.30 x 0.10 x 0.10 m, 3 kg) with weld grasps
# on its end faces.  Spatial task: d = 6, W_s is 6 x 12.  SI units.
name: ur5_pair_rigid
task: spatial
gravity: [0.0, 0.0, -9.81]
arms:
  - name: left
    base: {position: [0.0, 0.0, 0.0]}
    urdf: {package: example-robot-data, path: robots/ur_description/urdf/ur5_robot.urdf}
    grasp_frame: tool0
    ik:
      method: newton
      elbow: positive          # elbow_joint (index 2) > 0: elbow up
      elbow_joint: 2
      q_init: [-0.42, -1.92, 2.032, -0.112, 1.151, -1.571]
  - name: right
    base: {position: [1.0, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
    urdf: {package: example-robot-data, path: robots/ur_description/urdf/ur5_robot.urdf}
    grasp_frame: tool0
    ik:
      method: newton
      elbow: positive
      elbow_joint: 2
      q_init: [-0.42, -1.92, 2.032, -0.112, 1.151, -1.571]
object:
  type: rigid
  mass: 3.0
  com: [0.0, 0.0, 0.0]
  # Solid box 0.30 x 0.10 x 0.10 m: I = m/12 (b^2 + c^2) about each axis.
  inertia: [[0.005, 0.0, 0.0], [0.0, 0.025, 0.0], [0.0, 0.0, 0.025]]
grasps:
  # Tool z axis points into the end face.
  - {arm: left, type: weld, position: [-0.15, 0.0, 0.0], rpy: [0.0, 1.5707963267948966, 0.0]}
  - {arm: right, type: weld, position: [0.15, 0.0, 0.0], rpy: [0.0, 1.5707963267948966, 3.141592653589793]}
nominal:
  position: [0.5, 0.0, 0.35]
  rpy: [0.0, 0.0, 0.0]
controller:
  # Computed torque in object space with the QP distribution (ProxQP) and a 30 N
  # squeeze (the 6 named directions: squeeze, shear_1, shear_2 [N], torsion,
  # bending_1, bending_2 [N m]), open loop on the model (no wrist F/T integral:
  # paper_rigid shows that one), so the plant's error below shows in it: measured
  # over the 1.2 s run, the plant's squeeze ends at 29.80 N, shear_1 at 0.74 N,
  # bending_1 at 0.33 N m; pose error max 6.9e-4 m (z) / 4.3e-4 rad (rz); peak
  # |tau| 31.2 N m.
  gains: {kp: 400.0, kd: 40.0}
  distribution: {solver: proxqp}
  internal_demand: [30.0, 0.0, 0.0, 0.0, 0.0, 0.0]
# Lift the box 0.1 m, move it 0.05 m sideways (y) and turn it 0.2 rad about z in 0.8 s.
reference: {type: minimum_jerk, goal: [0.0, 0.05, 0.1, 0.0, 0.0, 0.2], start: 0.0, duration: 0.8}
plant:
  # The plant differs from the model: the box 10 % heavier, each grasp 5 mm off
  # along y (R_p axes) in opposite directions.
  mismatch: {mass_scale: 1.1, grasp_offsets: [[0.0, 0.005, 0.0], [0.0, -0.005, 0.0]]}
run: {duration: 1.2}
