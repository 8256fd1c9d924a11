"""BOP dataset and results I/O, estimate-to-ground-truth matching, and the bridge node that publishes pose pairs."""
