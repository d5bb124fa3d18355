# Dynamic response with the valves close to the motor (0.7 m tubes), thesis §4.2.4.
# G = phi/u_p around an operating point: the directional valve held, the exhaust valve command
# swept (10 chirps with 5 s rest; the first 2 dropped, the other 8 averaged) and then a PRBS.
# Logged at 1 kHz, resampled to 500 Hz; ARX/ARMAX/OE/BJ/n4sid models in results.json, the
# chosen one in model.json of the run folder.
#
# Check:  benchctl validate protocols/identification_0.7m.yaml
# Run:    benchctl run protocols/identification_0.7m.yaml
# Short:  benchctl run protocols/identification_0.7m.yaml --set chirp.repeats=3 --set chirp.discard=1

name: identification_0.7m
experiment: identification
description: >
  Chirp train and PRBS on the exhaust valve command around a steadily turning operating point,
  valves close to the motor (0.7 m tubes).
backend: sim
seed: 0

bench:
  supply_bar: 4.0
  tubes:
    inlet_a_m: 0.7
    inlet_b_m: 0.7
    exhaust_m: 0.7
    inner_diameter_mm: 2.5
  prony_brake:
    static_mNm: 7.32
    kinetic_mNm: 5.37
  effects: {}

# The steady motion the excitation rides on: inlet A supplied, exhaust valve part open.
operating_point:
  dir: 1
  u_prop_V: 6.5                  # turns steadily, well below the rated speed
  settle_s: 3.0
  start:                         # from the primed, stalled bench
    reverse_s: 0.1               # directional valve reversed briefly: rocks the rotor off a dead angle
    kick_V: 8.0
    kick_s: 0.5

chirp:
  f0_hz: 0.2
  f1_hz: 20.0                    # below the 250 Hz Nyquist frequency of the 500 Hz data
  duration_s: 15.0
  method: logarithmic
  amplitude_V: 0.3               # 6.2-6.8 V: inside the 5-10 V range, the shaft never stops
  rest_s: 5.0                    # thesis: 5 s rest between chirps
  repeats: 10                    # thesis: 10 chirps ...
  discard: 2                     # ... the first 2 dropped, the other 8 averaged

prbs:
  n_bits: 9                      # 511 bits per period
  bit_ms: 20                     # flat spectrum up to about 25 Hz
  amplitude_V: 0.3
  periods: 3
  discard: 1
  settle_s: 2.0

sampling:
  log_hz: 1000
  resample_hz: 500               # thesis: 1 kHz resampled to 500 Hz

identification:
  input: u_prop
  output: phi
  max_lag: 25
  confidence: 0.99

acceptance:
  min_fit_sim_pct: 50.0          # chosen model, simulated on the PRBS validation data
