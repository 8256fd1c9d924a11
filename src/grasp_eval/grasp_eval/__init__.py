"""The grasp-eval command line: starts the node graph as processes, records bags, doctor, demo."""
