# A node of the graph announces on /grasp_eval/ready, once, that it is ready: its
# subscriptions exist and its own outputs reach the nodes it waited for. The topic is
# latched (transient local, depth 1 per publisher), so a node that starts later still gets
# every announcement. A node that must not publish before a named node listens waits for
# that node's announcement, and for its publisher to be matched with every announced
# subscriber of the topic (subscribes), instead of an anonymous subscriber count that any
# tool (a Foxglove relay) could fill.

std_msgs/Header header          # stamp: when sent
string run_id                   # the run it serves ("" = any run, e.g. a remote worker)
string node                     # the node's name in the graph (e.g. grasp_eval_metrics)
string[] subscribes             # topics it subscribes to: names or fnmatch patterns ("/grasp_eval/*")
