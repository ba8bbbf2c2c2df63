"""Recording runs to MCAP (rosbag2's form) and reading them back; no rclpy needed to write."""
