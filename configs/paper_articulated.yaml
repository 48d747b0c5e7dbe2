# Case 3 of shared/paper-benchmark.md: the two planar 3R arms of Table I
# holding an articulated object: two rigid halves joined by a planar compliant
# joint at the centre; all 6 joints actuated.  SI units.
# XX = YY = ZZ per link keeps each inertia tensor physical; only ZZ plays a
# part in planar motion (benchmark page, "Arms").
name: paper_articulated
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
object:
  type: articulated
  parts:
    # Each half 0.3 m long, 1.0 kg, I_zz 0.0075 kg m^2 about its own centre;
    # its node (attachment point) is the grasp point at its outer end.
    - {name: left, mass: 1.0, com: [-0.15, 0.0, 0.0], inertia: 0.0075, node: [-0.3, 0.0, 0.0]}
    - {name: right, mass: 1.0, com: [0.15, 0.0, 0.0], inertia: 0.0075, node: [0.3, 0.0, 0.0]}
  joints:
    - parts: [left, right]
      position: [0.0, 0.0, 0.0]
      stiffness: [1.0e4, 1.0e4, 50.0]   # k_x, k_y [N/m], k_theta [N m/rad]
  modes: {basis: free_free}             # all 3 elastic coordinates
  damping: {ratio: 0.01}                # on each of the three elastic modes
grasps:
  - {arm: arm1, type: planar, position: [-0.3, 0.0, 0.0]}
  - {arm: arm2, type: planar, position: [0.3, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
nominal:
  pose: [0.6, 0.6, 0.0]
controller:
  rate: 1000.0
  gains: {kp: 400.0, kd: 40.0, elastic_kp: 400.0, elastic_kd: 40.0, elastic_ki: 4000.0}
reference: {type: minimum_jerk, goal: [0.1, 0.0, 0.1], start: 0.0, duration: 1.0}
run: {duration: 1.5}
