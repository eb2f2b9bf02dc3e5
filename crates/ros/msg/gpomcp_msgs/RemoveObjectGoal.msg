# Grasp the object inside this box and put it away (a real robot serves it
# with its own grasping stack; the simulated Fetch by the object's true
# move-ability).
# The box centre and orientation, in the map frame.
geometry_msgs/PoseStamped pose
# The box's full extents along its own axes (m).
geometry_msgs/Vector3 size
