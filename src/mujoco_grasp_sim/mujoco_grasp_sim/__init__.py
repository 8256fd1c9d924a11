"""MuJoCo grasp trials: object models, the Franka Hand and an underactuated hand, reference grasps, the four-stage open-loop policy and the simulator node."""
