Header header
actionlib_msgs/GoalID goal_id
RemoveObjectGoal goal
