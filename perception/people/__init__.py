"""People seen by the robot: detection and ranging from stereo geometry (:mod:`.detect`,
:mod:`.pipeline`), tracking and identity (:mod:`.track`, :mod:`.appearance`), analytic
perception for the model world (:mod:`.analytic`)."""
