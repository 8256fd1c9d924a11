"""Symmetry-aware pose-error metrics, grasp-success aggregation, AUC, tables and plots, and the metrics node."""
