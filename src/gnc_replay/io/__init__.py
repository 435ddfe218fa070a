"""Files: rosbag2 bags (rosbags), SPICE kernels (spiceypy), CSV and JSON products."""
