# One command or state interface of a hardware component.
string name              # <prefix>/<interface>, e.g. shoulder_pan_joint/position
string data_type         # the value's type, e.g. double
bool is_available        # its component is in a state that provides it
bool is_claimed          # an active controller holds it (command interfaces only)
