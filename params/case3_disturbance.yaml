# Case 3 (Section IV): "external disturbances with an amplitude of about 1 degree ... added
# to the payload swing between about 8 s and 9 s", read as a knock on the payload: a
# half-sine force of 0.1 s at 8 s whose peak sets the payload of a held trolley swinging
# at 1 deg (crane_sim.model.knock_force: 0.764596 N on the nominal testbed). The steady
# push that holds the payload at 1 deg for a second is the case `wind`
# (case5_wind.yaml). Load after testbed.yaml.
crane_sim:
  ros__parameters:
    disturbance_force: 0.764596   # [N] peak of the half sine
    disturbance_start: 8.0        # [s]
    disturbance_end: 8.1          # [s]
    disturbance_shape: half_sine
