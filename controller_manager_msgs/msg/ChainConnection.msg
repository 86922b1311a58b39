# One link of a controller chain: a controller whose exported references this one writes.
string name                          # the controller that exports the references
string[] reference_interfaces        # the references of it that this controller claims
