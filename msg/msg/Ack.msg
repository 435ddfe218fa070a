# Flow-control acknowledgement from a downstream node to the player (--max mode):
# the number of messages of a topic the node has processed so far.
std_msgs/Header header
string node                      # acknowledging node's name
string topic                     # topic acknowledged
uint64 count                     # messages of that topic processed
