"""ROS glue shared by grasp_eval's nodes: topics and QoS, the node runner, message
conversions and markers. Pure cores never import it."""
