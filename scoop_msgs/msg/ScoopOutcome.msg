# The outcome of one executed scoop of a mission, published on /scoop/outcomes and
# appended to the mission's MCAP record as soon as the volume is measured.

uint16 SUCCESS=0             # scoop executed and measured
uint16 PLANNING_FAILED=1     # no action of the ranked list could be planned
uint16 EXECUTION_FAILED=2    # the arm driver aborted (force/tracking limit, controller down)
uint16 MEASUREMENT_FAILED=3  # the volume could not be measured

std_msgs/Header header       # stamp: time of the measurement; frame_id: tray
string mission_id            # the mission this scoop belongs to
uint16 attempt               # 1-based attempt number within the mission
string observation_id        # id of the RGBDObservation the decision was made on
ScoopAction action           # the executed action (tray frame)
float64 surface_z            # m, terrain height at the scoop start in the tray frame
string policy                # codega-ucb | greedy | vol-max | random
float64 predicted_mean       # m^3, model mean for the action (0 for vol-max and random)
float64 predicted_std        # m^3, model standard deviation for the action
float64 acquisition          # value of the acquisition function for the action
uint32 rank                  # 0 = best-ranked action; > 0 when better ones failed to plan
float64 volume               # m^3, measured scooped volume
float64 threshold_volume     # m^3, the mission's required volume B
bool reached_threshold       # volume >= threshold_volume
uint16 error_code            # one of the constants above
string error_msg             # empty on SUCCESS, otherwise a sentence saying what went wrong
StageTimes stage_times       # s per stage of this attempt (NaN: not run; see StageTimes.msg)

# How the planner's belief moves (model policies; NaN for vol-max and random).
ScoopAction runner_up              # the next action ranked below this one, at another start
float64 runner_up_mean             # m^3, its posterior mean at this decision
float64 runner_up_std              # m^3
float64 previous_mean              # m^3, posterior mean at the previous attempt's action, at this
                                   # decision (after that attempt's outcome; NaN on the first)
float64 previous_std               # m^3
float64 previous_runner_up_mean    # m^3, the same at the previous attempt's runner_up
float64 previous_runner_up_std     # m^3
