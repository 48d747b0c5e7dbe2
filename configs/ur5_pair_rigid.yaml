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
  # Computed torque in object space with the QP distribution (ProxQP); no
  # internal-wrench demand (zero in the 6 named directions).
  gains: {kp: 400.0, kd: 40.0}
  distribution: {solver: proxqp}
reference: {type: hold}
run: {duration: 1.0}
