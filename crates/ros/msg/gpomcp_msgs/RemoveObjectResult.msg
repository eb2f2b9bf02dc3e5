# Whether the object was grasped and put away.
bool removed
# Why not, when it was not.
string message
