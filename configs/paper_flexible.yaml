# Case 2 of shared/paper-benchmark.md: the two planar 3R arms of Table I
# holding a flexible steel strip; arm 2 passive.  SI units.
# The cell lies on a horizontal table: gravity acts along -z, normal to the plane
# of motion, and does no work in it (the planar model's in-plane gravity is zero,
# no joint about +z feels it), so at rest the strip is straight and every joint
# torque is zero.  In a vertical plane (gravity [0, -9.81, 0]) arm 2 would hang on
# the strip: grasp frames 0.48 and 0.27 rad from the object frame, 667 MPa at arm
# 1's grasp (converged basis), outside the linear modal model (`coopctl describe`
# reports both, against 0.1 rad and the yield strength).
# XX = YY = ZZ per link keeps each inertia tensor physical; only ZZ plays a
# part in planar motion (benchmark page, "Arms").
name: paper_flexible
task: planar
gravity: [0.0, 0.0, -9.81]
arms:
  - name: arm1
    base: {position: [0.0, 0.0, 0.0]}
    mdh: &table
      - {sigma: 0, d: 0.0, XX: 5.0, YY: 5.0, ZZ: 5.0, M: 10.0}
      - {sigma: 0, d: 0.5, XX: 5.0, YY: 5.0, ZZ: 5.0, M: 5.0}
      - {sigma: 0, d: 0.5, XX: 4.0, YY: 4.0, ZZ: 4.0, M: 5.0}
      - {sigma: 2, d: 0.2}
    ik: {method: planar_3r, elbow: negative}   # elbow outward: q2 < 0
  - name: arm2
    base: {position: [1.2, 0.0, 0.0]}
    mdh: *table
    ik: {method: planar_3r, elbow: positive}   # elbow outward: q2 > 0
    actuated: [false, false, false]            # case 2: arm 2 is passive
object:
  # Steel strip 0.6 m long, 0.003 m in-plane height, 0.05 m out-of-plane width,
  # bending in the x-y plane plus axial stretch (planar Euler-Bernoulli).
  type: beam
  length: 0.6
  section: {type: rectangle, height: 0.003, width: 0.05}
  # yield_strength: mild structural steel (ASTM A36, 250 MPa), the limit on the
  # bending stress runs report (not part of the benchmark page).
  material: {E: 210.0e9, density: 7850.0, nu: 0.3, yield_strength: 250.0e6}
  elements: 40
  # The paper's 22 free-free modes (the benchmark page's basis).  They cannot carry
  # the grasp moments (a free-free mode has zero moment at the strip's ends), so the
  # closed chain's first five frequencies (0.718, 2.82, 48.5, 132.6, 261.0 Hz) are
  # 2.0, 5.9, 8.5, 8.2 and 8.8 % above the converged chain's (the full FE's 120
  # modes, or Craig-Bampton with the grasp nodes as interface: 0.703, 2.66, 44.7,
  # 122.5, 239.8 Hz); doubling to 44 free-free modes still moves them by up to 4 %.
  # `coopctl describe` prints this check.
  modes: {basis: free_free, count: 22}     # 22 elastic coordinates
  damping: {ratio: 0.002}
grasps:
  - {arm: arm1, type: planar, position: [-0.3, 0.0, 0.0]}
  - {arm: arm2, type: planar, position: [0.3, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
nominal:
  pose: [0.6, 0.6, 0.0]
plant:
  dt: 1.0e-3
  # Start at rest (the strip straight) with its first (free-free) mode excited:
  # 5 mm peak nodal displacement, at the tips (grasp frames 0.039 rad from the
  # object frame, 78 MPa peak: in the linear range).  (shape: locked excites the
  # held strip's first mode instead, the arms at rest at equilibrium.)
  initial: {equilibrium: true, excite: {mode: 1, deflection: 0.005}}
  # What the controller reads: a real cell's sensors, at their data-sheet defaults
  # (coopctl/sim/sensor_specs.py): a 20-bit absolute encoder on every joint, passive
  # arm 2's included (Yaskawa SGMCS direct drive, 2 pi / 2^20 rad per count), an ATI
  # Delta SI-330-30 wrist force/torque sensor at each grasp (1/16 N, 0.00375 N m
  # resolution, 0.044 N noise), each read 1 ms late at 1 kHz.  The controller's
  # observer (controller.observer) estimates the strip's modes from them.
  sensors: {set: cell}
  # Strain gauges on the strip's top fibre (+y) may join them (none by default): a
  # foil gauge (gauge factor ~2, HBK LY / Micro-Measurements CEA) in a quarter bridge
  # on a 24-bit bridge input, 1e-6 noise (chosen as typical, no data sheet figure
  # found: coopctl/sim/sensor_specs.py), read with the encoders.  Without the wrist
  # F/T, gauges at nodes 10, 20, 30 damp the strip to 1 % energy in 0.467 s (0.436 s
  # on the F/T):
  # sensors:
  #   set: cell
  #   force_torque: null
  #   strain_gauges: {nodes: [10, 20, 30]}   # or points: [[-0.15, 0, 0], ...] in R_p [m]
controller:
  # The controller's own model: 4 Craig-Bampton coordinates (the grasp nodes as
  # interface) read from the plant's 22 free-free ones by mass-weighted projection.
  modes: {basis: craig_bampton, count: 4}
  # Collocated joint PD of arm 1 on its encoders.  kd 20 N m s/rad: with the
  # encoders 1 ms late and the rates through a 200 Hz differentiator, kd 100 drives
  # the plant's 301 Hz mode unstable (joint loop alone: spectral radius 1.000872);
  # at kd 20 the joint loop alone is stable (0.999997) and the LQG as before.
  gains: {joint_kp: 2000.0, joint_kd: 20.0}
  # The drives' limits, applied by the limits QP every tick (a run beyond them ends as
  # diverged).  Torque: the maximum acceleration torque T2B (1000 cycles/hour) of a
  # planetary gear of these arms' size, Beckhoff AG3210 data sheet, ratio 5: NP035
  # 250 N m at the shoulder and elbow, NP025 100 N m at the wrist.  Rate: the full
  # torque in 10 ms (chosen: a servo drive's current loop rises far faster; this is
  # what the gear takes without shock), 25 N m and 10 N m per 1 ms tick.
  distribution: {tau_limit: [250.0, 250.0, 100.0], rate_limit: [2.5e4, 2.5e4, 1.0e4]}
  # Elastic LQR on the torque increments (roll-off against spillover into the
  # plant's 127 and 273 Hz modes), with integral action on the pose error, acting
  # on the observer's estimate (controller.observer: defaults).  On the cell's
  # sensors with the drives' limits the vibration energy is at 1 % from 0.436 s
  # (0.432 s for the same LQR on the plant's own state, the oracle set, 0.392 s
  # without limits; the joint loop alone, without this section, is stable but its
  # slowest time constant is 397 s: tests/control/test_sensed_loops.py).
  # Measured on the plant's state before the sensors, without limits: the integral
  # holds the pose closer (over the first 1 s, 3.4 mm, 8.6 mm, 27 mrad peak with
  # it, 5.0 mm, 9.1 mm, 29 mrad without), at the cost of a slower decay (0.45 s,
  # 0.38 s without).
  lqr: {pose_weight: 10.0, velocity_weight: 0.1, elastic_weight: 1000.0,
        torque_weight: 1.0e-3, rate_weight: 0.3, integral_weight: 1.0e4}
reference: {type: hold}
run: {duration: 2.0}
