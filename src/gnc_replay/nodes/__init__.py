"""ROS 2 adapters: thin nodes that turn messages into arrays, call the core, and publish."""
