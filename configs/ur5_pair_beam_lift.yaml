# The two UR5s of ur5_pair_beam.yaml holding the same spatial aluminium beam
# (0.30 m, 0.02 x 0.04 m section, 20 frame elements, 8 free-free modes) with
# weld grasps, lifting it 0.1 m and turning it 0.2 rad about z in 2 s
# (minimum jerk).  d + N = 14 > a = 12: flexible class, so the controller is the
# collocated joint PD hold on the two-step feedforward plus the elastic LQR.
name: ur5_pair_beam_lift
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
  rate: 1000.0
  # Joint PD on every UR5 joint [N m/rad, N m s/rad], on top of the feedforward
  # (object acceleration imposed, elastic accelerations least squares in the
  # remaining freedom: a = 12 > d = 6; the holding torque at rest).
  gains: {joint_kp: 3000.0, joint_kd: 30.0}
  # Elastic LQR on the torque increments, the paper_flexible weights.  Measured,
  # full 2.5 s run (plant mismatch and kick below): stable, pose error max 4.2e-4 m
  # (z) and 9.4e-5 rad (rz), RMS 6.5e-5 m / 2.3e-5 rad; peak |tau| 9.4 N m;
  # vibration energy peak 1.8e-4 J.  Over the first 0.5 s without this section:
  # pose error max 3.3e-4 m / 3.3e-5 rad, but the kick's vibration peaks at
  # 1.6e-3 J (9 times) and is at 1.8e-6 J at 0.5 s (4.5e-7 J with the LQR).
  lqr: {pose_weight: 10.0, velocity_weight: 0.1, elastic_weight: 1000.0,
        torque_weight: 1.0e-3, rate_weight: 0.3}
reference: {type: minimum_jerk, goal: [0.0, 0.0, 0.1, 0.0, 0.0, 0.2], start: 0.0, duration: 2.0}
run: {duration: 2.5}
plant:
  # The oracle set: the controller reads the plant's own state (a comparison study,
  # labelled "sensors: oracle" in the run's metrics).  On the cell's sensors (encoders
  # and wrist F/T, 1 ms late) the collocated joint PD of these gains is unstable: a
  # 137 Hz beam mode grows through wrist joint 6 (energy from rest to 1 J in 0.94 s;
  # with the wrists at kp 300, kd 0.3 it still grows, 0.33 J at 2.5 s).  Retuning
  # the UR5 joint loop for the sensors' delay is open (issue 16).
  sensors: {set: oracle}
  # The plant differs from the model: 2 % heavier beam, 2 % softer (at 5 % the
  # plant's held shape strays from its own static deflection after each LQR
  # re-design: the energy about it rose x1.24 across the one at 0.654 s, x1.03 at 2 %).
  mismatch: {mass_scale: 1.02, stiffness_scale: 0.98}
  # Kicked at the start, as ur5_pair_beam: the beam moving at 0.02 m/s (y) and
  # 0.05 m/s (z), the arms with it (the beam's own modes, 1159 Hz and up, are above
  # the loop's Nyquist frequency: not excited).
  initial: {equilibrium: true, twist: [0.0, 0.02, 0.05, 0.0, 0.0, 0.0]}
