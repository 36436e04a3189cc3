"""What the robot senses: the 360 deg LIDAR raycast and the person detector's noisy tracks."""
