"""Plant simulator node of the sccdc stack (the node itself arrives with the ROS issue)."""
