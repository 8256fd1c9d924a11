"""Pose pairs from BOP results (through grasp_eval_core), and the bridge node that publishes them."""
