# attend_msgs/msg/PersonTracks: the person tracker's output for one scan, as attend_jax's runtime reads it.
# Every value is in the robot's base frame (header.frame_id, e.g. base_link): x forward, y left, z up.
std_msgs/Header header  # stamp: when the persons were detected (the scans' clock); frame_id: the base frame
int64 target_id  # tracks[i].id of the attended person; -1: none chosen (the robot stops)
PersonTrack[] tracks  # every person detected, the target among them
