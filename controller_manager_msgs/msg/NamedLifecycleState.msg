# A controller's or hardware component's name and its lifecycle state.
string name                  # the controller or component
lifecycle_msgs/State state   # its current lifecycle state
