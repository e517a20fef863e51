# A named point of a route: a fix of a flight plan or a node of the terminal-area graph.
string name
geometry_msgs/Point position    # ENU position [m] in the frame of the enclosing header; z = planned altitude [m]
