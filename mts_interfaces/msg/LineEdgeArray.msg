# The line-sensor edges that occurred during one sample period, oldest first.
# In simulation one message is published per plant sample, even when empty.
std_msgs/Header header         # stamp: end of the period covered
LineEdge[] edges
