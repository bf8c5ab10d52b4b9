# Simulation cases of Section 5.1, as data. Read by the plant (node and
# in-process). "scale": plant parameters multiplied at t = 0 (the controller is
# not told). "events": step-aligned changes; "impulse" adds a load torque over
# [t, t + duration); "mass_scale" multiplies a mass from t on. "loads":
# T_L = amplitude * sin(omega * t) on a joint for the whole run.
cases:
  I:
    description: "nominal parameters, T_L = 0"
  II:
    description: "sigma0, sigma1, sigma2, a and d1+ at 1.5 x nominal"
    scale: {sigma0: 1.5, sigma1: 1.5, sigma2: 1.5, a: 1.5, deadzone_plus: [1.5, 1.0]}
  III_i:
    description: "link 2: impulse T_L2 = 2500 Nm at 1 s (one sample), m2 = 20 x m2n from 3 s"
    events:
      - {type: impulse, t: 1.0, joint: 2, torque: 2500.0, duration: 0.001}
      - {type: mass_scale, t: 3.0, mass: m2, factor: 20.0}
  III_ii:
    description: "link 2: T_L2 = 10 sin(2.5 t) Nm for the whole run"
    loads:
      - {joint: 2, amplitude: 10.0, omega: 2.5}
