"""Numerical core: numpy arrays, SI units, frames named. Imports no rclpy and no messages."""
