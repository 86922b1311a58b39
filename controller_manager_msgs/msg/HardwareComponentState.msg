# One hardware component (system, actuator or sensor) of the resource manager.
string name                                # the component's name in the robot description
string type                                # system, actuator or sensor
bool is_async                              # read/written in its own thread
uint16 rw_rate                             # Hz of its read and write
string class_type                          # deprecated: plugin_name holds the same
string plugin_name                         # the hardware plugin that implements it
lifecycle_msgs/State state                 # its lifecycle state
HardwareInterface[] command_interfaces     # the command interfaces it provides
HardwareInterface[] state_interfaces       # the state interfaces it provides
