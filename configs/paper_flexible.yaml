# Case 2 of shared/paper-benchmark.md: the two planar 3R arms of Table I
# holding a flexible steel strip; arm 2 passive.  SI units.
# XX = YY = ZZ per link keeps each inertia tensor physical; only ZZ plays a
# part in planar motion (benchmark page, "Arms").
name: paper_flexible
task: planar
gravity: [0.0, -9.81, 0.0]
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
  material: {E: 210.0e9, density: 7850.0, nu: 0.3}
  elements: 40
  modes: {basis: free_free, count: 22}     # 22 elastic coordinates
  damping: {ratio: 0.002}
grasps:
  - {arm: arm1, type: planar, position: [-0.3, 0.0, 0.0]}
  - {arm: arm2, type: planar, position: [0.3, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
nominal:
  pose: [0.6, 0.6, 0.0]
plant:
  dt: 1.0e-3
  # Start at the static deflection with the strip's first (free-free) mode
  # excited: 5 mm peak nodal displacement, at the tips.  (shape: locked excites
  # the held strip's first mode instead, the arms at rest at equilibrium.)
  initial: {equilibrium: true, excite: {mode: 1, deflection: 0.005}}
controller:
  # The controller's own model: 4 Craig-Bampton coordinates (the grasp nodes as
  # interface) read from the plant's 22 free-free ones by mass-weighted projection.
  modes: {basis: craig_bampton, count: 4}
  gains: {joint_kp: 2000.0, joint_kd: 100.0}     # collocated joint PD of arm 1
  # Elastic LQR on the torque increments (roll-off against spillover into the
  # plant's 127 and 273 Hz modes), with integral action on the pose error (without
  # it, +-5 % mismatch drives the slow swing of the passive arm 2 to 9 cm and
  # torque bursts of 6e4 N m within 10 s; at 1e5 the integral destabilises
  # the 22-mode loop).  Remove this section for the joint PD alone.
  lqr: {pose_weight: 10.0, velocity_weight: 0.1, elastic_weight: 1000.0,
        torque_weight: 1.0e-3, rate_weight: 0.3, integral_weight: 1.0e4}
reference: {type: hold}
run: {duration: 2.0}
