# Motor speed and torque, thesis 4.2.2 (result 4.3.2, Fig. 4.8), and the free-running points of
# the NSK EX-203c datasheet (22 000 rpm / 42 NL/min at 0.25 MPa, 27 000 rpm / 72 NL/min at 0.4 MPa).
#
#   benchctl validate protocols/torque_speed.yaml
#   benchctl run protocols/torque_speed.yaml [--set torque_speed.repeats=2]

name: torque_speed
experiment: torque_speed
description: >
  Steady speed against Prony-brake torque at 3 and 4 bar (5 settings x 5 repeats,
  linear fit per pressure), then free running at 0.25 and 0.4 MPa with air consumption.
backend: sim
seed: 0

bench:
  supply_bar: 4.0                # replaced per run by torque_speed.supplies_bar / free_running.supplies_MPa
  tubes: {inlet_a_m: 0.7, inlet_b_m: 0.7, exhaust_m: 0.7, inner_diameter_mm: 2.5}
  prony_brake: {static_mNm: 7.32, kinetic_mNm: 5.37}   # replaced per run by the settings below
  effects: {}

torque_speed:
  supplies_bar: [3.0, 4.0]       # thesis: 3 and 4 bar
  brake_kinetic_mNm: [0.5, 6.0, 12.0, 18.0, 24.0]   # loose -> tight, sliding torque
  static_to_kinetic: 1.363       # the thesis brake: 7.32 / 5.37
  repeats: 5                     # thesis: five measurements per setting
  repeat_scatter: 0.08           # bolts re-tightened by hand: 8 % (1 sigma) brake torque scatter, seeded
  run_ms: 3000                   # long enough to reach a steady speed
  average_ms: 800                # speed and torque averaged over the last 0.8 s
  exhaust_u_V: 10.0

free_running:
  supplies_MPa: [0.25, 0.4]      # datasheet drive pressures (gauge)
  run_ms: 4000
  average_ms: 1000

acceptance:
  negative_slope: true
  free_running:
    - {supply_MPa: 0.25, speed_rpm: 22000, speed_tolerance: 0.15, air_NL_min: 42, air_tolerance: 0.20}
    - {supply_MPa: 0.4,  speed_rpm: 27000, speed_tolerance: 0.15, air_NL_min: 72, air_tolerance: 0.20}
