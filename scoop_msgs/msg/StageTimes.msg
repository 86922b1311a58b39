# Wall time of each stage of one mission attempt, in s (the operator's overhead breakdown).
# NaN = the stage did not run in this attempt (the attempt ended before it), or, for record,
# was not over yet when the message was made: the outcome published on /scoop/outcomes and
# appended to the record is made before it is recorded, so its record time is NaN there; the
# CollectSample result's outcomes and read_record's carry it.

float64 observe   # capture of the RGB-D observation (~/capture), after the move below
float64 patches   # patch extraction at the grid's distinct starts (vol-max, random: the height map)
float64 score     # the scorer's posterior over the grid (vol-max: the swept volumes; random: 0)
float64 rank      # ranking the grid by the policy's acquisition
float64 plan      # planning down the ranking until a scoop plans
float64 execute   # the scoop on the arm, with the move to the measuring pose after an abort
float64 measure   # the volume measurement at the measuring pose
float64 record    # appending the outcome to the mission record (fsync) and publishing it
float64 move      # arm motion before the capture: the free move to the observing pose that
                  # clears the camera's view (0 when the arm was there; NaN: not timed, as in
                  # records written before this field)
float64 overlap   # of observe, patches, score, rank and plan: the part that ran while the arm still
                  # moved to the observing pose (early capture); the overhead outside arm motion
                  # is every stage but move and execute, less this (NaN: not timed, older records)
