import pytest

from reloc3r_tiny import tiny_network


@pytest.fixture(scope="session")
def tiny_net():
    return tiny_network()
