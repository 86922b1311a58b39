# Published by the controller manager whenever a controller or a hardware component changes
# its lifecycle state.
std_msgs/Header header                      # when the change happened
NamedLifecycleState[] controllers           # every controller and its state after the change
NamedLifecycleState[] hardware_components   # every hardware component and its state
