# Case 2 (Section IV): cable length 0.75 -> 0.6 m in the plant only; the controller's
# nominal model and the Table I gains stay as they are. Load after testbed.yaml.
crane_sim:
  ros__parameters:
    cable_length: 0.6        # [m]
