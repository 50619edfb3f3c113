"""Transport port (rclpy and Cyclone DDS adapters), message types, shared I/O and seeds."""
