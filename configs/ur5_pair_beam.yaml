# The two UR5 arms of ur5_pair_rigid holding a flexible aluminium beam with
# weld grasps at its ends.  Beam: 0.30 m long, solid rectangle 0.02 m high
# (y) x 0.04 m wide (z), E = 69 GPa, nu = 0.33, rho = 2700 kg/m^3 (0.648 kg);
# 20 spatial frame elements, 8 free-free modes.  d + N = 14 > a = 12: flexible.
name: ur5_pair_beam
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
  type: beam
  length: 0.30
  section: {type: rectangle, height: 0.02, width: 0.04}
  material: {E: 69.0e9, density: 2700.0, nu: 0.33}
  elements: 20
  # Craig-Bampton, the two weld grasps' nodes as interface (12 DOFs: 6 constraint
  # coordinates after the 6 rigid motions) plus 2 fixed-interface modes: the first
  # five closed-chain frequencies (35.816, 54.880, 115.469, 136.697, 262.150 Hz)
  # move by 2.1e-5 relative when the count doubles to 16 (`coopctl describe`
  # prints the check; 8 free-free modes were 10-51 % above the converged chain).
  modes: {basis: craig_bampton, count: 8}
  damping: {ratio: 0.005}
grasps:
  - {arm: left, type: weld, position: [-0.15, 0.0, 0.0], rpy: [0.0, 1.5707963267948966, 0.0]}
  - {arm: right, type: weld, position: [0.15, 0.0, 0.0], rpy: [0.0, 1.5707963267948966, 3.141592653589793]}
nominal:
  position: [0.5, 0.0, 0.35]
  rpy: [0.0, 0.0, 0.0]
controller:
  # Flexible class (a = 12 < d + N = 14): joint PD hold on every UR5 joint
  # [N m/rad, N m s/rad] on top of the feedforward; no elastic LQR
  # (ur5_pair_beam_lift.yaml runs one with the LQR).
  gains: {joint_kp: 3000.0, joint_kd: 30.0}
# Move the beam 0.03 m (x), 0.02 m (y), 0.05 m up (z) and turn it 0.1 rad about z in 0.5 s.
reference: {type: minimum_jerk, goal: [0.03, 0.02, 0.05, 0.0, 0.0, 0.1], start: 0.0, duration: 0.5}
run: {duration: 1.0}
plant:
  # The oracle set: the controller reads the plant's own state (a comparison study,
  # labelled "sensors: oracle" in the run's metrics).  On the cell's sensors (encoders
  # and wrist F/T, 1 ms late) the collocated joint PD of these gains is unstable: a
  # 137 Hz beam mode grows through wrist joint 6 (energy from rest to 1 J in 0.94 s;
  # with the wrists at kp 300, kd 0.3 it still grows, 0.33 J at 2.5 s).  Retuning
  # the UR5 joint loop for the sensors' delay is open (issue 16).
  sensors: {set: oracle}
  # The plant differs from the model: 5 % heavier beam, 5 % softer.
  mismatch: {mass_scale: 1.05, stiffness_scale: 0.95}
  # Kicked at the start: the beam moving at 0.02 m/s (x) and 0.05 m/s (z), the
  # arms with it; the joint PD catches it.  The beam's vibration energy is then
  # mostly slow strain energy: its deflection under the arms' forces as they
  # catch and move it, not a ringing mode.  (Not an object mode excited as in
  # paper_flexible: this stiff beam's own modes are 1159 Hz and up, above the
  # 1 kHz loop's Nyquist frequency, and the plant's midpoint step shows the first
  # at 412 Hz: what such a run would show is the integrator.)  The recording's
  # automatic scene magnification sits at its x1000 ceiling: the drawn (slow)
  # deflection peaks at about 9e-6 m.
  initial: {equilibrium: true, twist: [0.02, 0.0, 0.05, 0.0, 0.0, 0.0]}
