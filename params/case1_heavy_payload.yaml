# Case 1 (Section IV): payload mass 1.025 -> 2.05 kg in the plant only; the controller's
# nominal model and the Table I gains stay as they are. Load after testbed.yaml.
crane_sim:
  ros__parameters:
    payload_mass: 2.05       # [kg]
