# The paper's testbed (Section IV): the simulated plant and the controller's nominal model.
# Usage: --ros-args --params-file params/testbed.yaml
# Model-based laws (LQR, ECC, SMC, and APD-SMC's epsilon) use crane_controller's plant.*
# values, never the simulator's; the case files change only crane_sim's.
crane_sim:
  ros__parameters:
    trolley_mass: 7.0        # m_x [kg]
    payload_mass: 1.025      # m_p [kg]
    cable_length: 0.75       # l [m]
    gravity: 9.81            # g [m/s^2]
    friction_coulomb: 4.4    # f0rx [N], eq. (3)
    friction_epsilon: 0.01   # epsilon [m/s], eq. (3)
    friction_k_rx: -0.5      # k_rx [N s^2/m^2], eq. (3)
crane_controller:
  ros__parameters:
    target_position: 0.6     # p_d [m], within the rail:
    travel_min: -0.05        # [m] as the driver's software travel limits
    travel_max: 1.05         # [m]
    plant:
      trolley_mass: 7.0
      payload_mass: 1.025
      cable_length: 0.75
      gravity: 9.81
      friction_coulomb: 4.4
      friction_epsilon: 0.01
      friction_k_rx: -0.5
