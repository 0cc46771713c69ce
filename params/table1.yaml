# Table I of the paper: the control gains of every law, unchanged in all experiments.
# Usage: --ros-args --params-file params/table1.yaml  (node crane_controller).
# Every gain is a live parameter <law>.<gain>; see docs/laws.md for units and meaning.
# Doubles are written with a dot (50.0: a YAML 50 is an integer, refused for a double);
# the options are booleans. Check a file before a run: python -m crane_control.paramfiles.
# pd and apdsmc_plus are not in the paper: their gains are this suite's defaults.
crane_controller:
  ros__parameters:
    apdsmc:
      k_p: 50.0          # [N/m]    eq. (19)
      k_d: 6.0           # [N s/m]  eq. (19)
      k_s: 10.0          # [N]      eq. (19)
      gamma: 8.0         # [m/(rad s)] eq. (7)
      alpha: 10.0        # [m/rad]  eq. (13)
      sigma: [20.0, 20.0, 20.0]   # diag of sigma, eq. (18) uses its inverse
      # use_sign: true   # a boolean option (not 0.0/1.0): sign(s) of eq. (17), not the paper's
    lqr:
      k1: 35.0           # [N/m]     eq. (33)
      k2: 20.0           # [N s/m]
      k3: -10.0          # [N/rad]
      k4: -5.4           # [N s/rad]
      # synthesize: true # a boolean option: k1..k4 computed by LQR (not in the paper)
    ecc:
      k_p: 20.0          # [N/m]     eq. (34)
      k_xi: 6.0          # [N s/m]
      lambda_theta: 8.0  # [m/(rad s)] eqs. (34)-(35)
    smc:
      lambda_11: 1.2     # [1/s]       eq. (36)
      lambda_21: -2.5    # [m/(rad s)]
      alpha_21: -0.3     # [m/rad]
      k_s: 1.3           # [m/s^2]
    pd:
      k_p: 40.0          # [N/m]   (not in the paper)
      k_d: 25.0          # [N s/m]
      k_theta: -10.0     # [N/rad]
      k_omega: -5.0      # [N s/rad]
    apdsmc_plus:         # not in the paper (docs/laws.md): APD-SMC's Table I gains, then its own
      k_p: 50.0          # [N/m]    as apdsmc
      k_d: 6.0           # [N s/m]
      k_s: 10.0          # [N]
      gamma: 8.0         # [m/(rad s)]
      alpha: 10.0        # [m/rad]
      sigma: [20.0, 20.0, 20.0]
      k_i: 38.0          # [N/(m s)] integral of int(s), within integral_band
      integral_band: 0.0022  # [m]
      k_v: 23.5          # [N s/m]  trolley damping
      friction_ff: 0.51  # [1]      fraction of the nominal friction fed forward
      lambda_ff: 2.3     # [1/s]    ... at x_dot - lambda_ff int(s)
