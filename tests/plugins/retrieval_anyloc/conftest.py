"""Shared fixtures of the retrieval_anyloc tests."""

import pytest
import torch


@pytest.fixture(autouse=True)
def single_thread():
    """Run on one thread: these tensors are small, and on a busy 2-core machine two threads
    contend with the other processes (10x slower); the previous setting is restored."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
