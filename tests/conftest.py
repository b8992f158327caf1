"""Test-wide settings."""

import torch

# One intra-op thread, as the pipeline uses by default: tests are many small tensor ops, and on a
# busy 2-core machine spinning worker threads make them an order of magnitude slower.
torch.set_num_threads(1)
