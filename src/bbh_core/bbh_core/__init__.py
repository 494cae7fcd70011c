"""ROS-free science of the Bath Bipedal Hoppers: hydraulic models, mechanics, sensors, controllers, analysis and typed robot parameters."""
