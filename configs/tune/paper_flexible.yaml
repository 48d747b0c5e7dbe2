# coopctl tune configs/paper_flexible.yaml --space configs/tune/paper_flexible.yaml
# The elastic LQR's weights, the collocated joint loop and the observer's process
# noise of paper_flexible on the cell's sensors (default sensors), searched for the
# least pose excursion and the fastest vibration decay, each the worst case over
# the nominal plant and both +-5 % mass and stiffness mismatches.
parameters:
  controller.lqr.pose_weight: {low: 1.0, high: 1.0e5, log: true}
  controller.lqr.velocity_weight: {low: 1.0e-3, high: 10.0, log: true}
  controller.lqr.elastic_weight: {low: 10.0, high: 1.0e5, log: true}
  controller.lqr.rate_weight: {low: 1.0e-2, high: 10.0, log: true}
  controller.lqr.integral_weight: {low: 1.0e2, high: 1.0e6, log: true}
  controller.gains.joint_kp: {low: 500.0, high: 5000.0, log: true}
  controller.gains.joint_kd: {low: 5.0, high: 30.0}
  controller.observer.acceleration_noise: {low: 1.0e-3, high: 1.0, log: true}
objectives: [pose_excursion, decay_time]
# The linear screen has no drive limits: a design that asks more than twice a
# drive's limit (the shipped design asks 1.61 times of the wrist, 161 N m against 100
# N m, on the mass -5 % plant) is one whose linear figures the plant will not follow.
constraints: {torque_ratio: 2.0, decay_time: 1.0}
variants:
  - {name: nominal}
  - {name: heavy_soft, set: [plant.mismatch.mass_scale=1.05, plant.mismatch.stiffness_scale=0.95]}
  - {name: light_stiff, set: [plant.mismatch.mass_scale=0.95, plant.mismatch.stiffness_scale=1.05]}
screen: {duration: 1.0}
confirm: {duration: 1.0, max_trials: 8}
sampler: {name: nsga2, seed: 0, batch: 20}
bound: {decay_times: [0.2, 0.3, 0.5]}   # the LP takes 1, 4 and 8 s
choose: {pose_excursion: 1.0, decay_time: 1.0}
