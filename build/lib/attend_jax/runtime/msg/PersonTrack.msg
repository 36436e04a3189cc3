# attend_msgs/msg/PersonTrack: one tracked person, in the base frame of the PersonTracks message holding it.
int64 id  # track id, the same for one person from message to message
geometry_msgs/Point position  # m, the person's centre on the floor (z is ignored)
geometry_msgs/Vector3 velocity  # m/s, the person's ground velocity expressed in the base frame, not relative to the robot (z is ignored)
float64 height  # m, the detected height (standing about 1.65, seated about 0.80)
float64 yaw  # rad, the direction the person's body faces, counter-clockwise from the base frame's x axis
