# One loaded controller as list_controllers reports it.
string name                              # the controller's name (its node's name)
string state                             # unconfigured, inactive, active or finalized
string type                              # its plugin class, e.g. joint_trajectory_controller/JointTrajectoryController
bool is_async                            # runs in its own thread instead of the manager's loop
uint16 update_rate                       # Hz at which the manager calls its update
string[] claimed_interfaces              # command interfaces it holds now (empty unless active)
string[] required_command_interfaces     # command interfaces it needs to become active
string[] required_state_interfaces       # state interfaces it reads
bool is_chainable                        # it can export references to a preceding controller
bool is_chained                          # a preceding controller claims its references now
string[] exported_state_interfaces       # state interfaces it exports (chainable only)
string[] reference_interfaces            # references it exports (chainable only)
ChainConnection[] chain_connections      # the controllers whose references it writes
