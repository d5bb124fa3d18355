# Torque-angle relation, thesis 4.2.1 (result 4.3.1, Fig. 4.7): Prony brake tightened above
# the stall torque, 4 bar, exhaust open, shaft stepped by hand through two full turns and the
# load-cell torque read at every step. Thesis result: the torque drops sharply every 72 deg.
#
#   benchctl validate protocols/torque_angle.yaml
#   benchctl run protocols/torque_angle.yaml [--set torque_angle.step_deg=0.5]

name: torque_angle
experiment: torque_angle
description: >
  Stall torque against shaft angle at 4 bar, two full turns in 1 deg steps;
  the analysis finds the period of the torque ripple from its spectrum.
backend: sim
seed: 0

bench:
  supply_bar: 4.0
  tubes: {inlet_a_m: 0.7, inlet_b_m: 0.7, exhaust_m: 0.7, inner_diameter_mm: 2.5}
  prony_brake:                   # tightened far above the motor's stall torque: the shaft cannot turn
    static_mNm: 200.0
    kinetic_mNm: 150.0
  effects: {}

torque_angle:
  turns: 2.0                     # thesis: two full rotations
  step_deg: 1.0                  # 1 deg or finer
  dwell_ms: 40                   # time at each angle
  settle_ms: 20                  # the settled torque is the mean over the last 20 ms of a dwell
  pressurise_ms: 500             # supply on, exhaust open, before the first reading
  exhaust_u_V: 10.0              # exhaust valve fully open
  phi0_deg: 0.0

acceptance:
  period_deg: 72.0               # 360 deg / 5 vanes (thesis 4.3.1)
  period_tolerance_deg: 5.0
  min_torque_mean_mNm: 7.32      # the motor must beat the Prony brake's break-away torque
