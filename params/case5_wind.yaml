# The case `wind` (not the paper's): a steady push on the payload between 8 s and 9 s, the
# horizontal force that holds the nominal payload at 1 deg, m_p g tan(1 deg) =
# 1.025 * 9.81 * tan(1 deg) = 0.175515 N (crane_sim.model.wind_disturbance). It was the
# model of Case 3 before Case 3 became a knock. Load after testbed.yaml.
crane_sim:
  ros__parameters:
    disturbance_force: 0.175515  # [N]
    disturbance_start: 8.0       # [s]
    disturbance_end: 9.0         # [s]
    disturbance_shape: constant
