"""Test-suite settings: one torch thread, so tests stay fast beside other work on a 2-core machine."""

import torch

torch.set_num_threads(1)
