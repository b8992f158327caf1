"""Both searchers of the plugin against the Searcher contract suite."""

import pytest

from lsgsfw.testing.contracts.searcher import SearcherContractSuite
from lsgsfw_plugins.search_photometric.config import AuthorsReprojectionSearchConfig, PhotometricSearchConfig
from lsgsfw_plugins.search_photometric.searcher import AuthorsReprojectionSearcher, PhotometricSearcher


class TestPhotometricContract(SearcherContractSuite):
    @pytest.fixture
    def searcher(self):
        return PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5))


class TestAuthorsReprojectionContract(SearcherContractSuite):
    @pytest.fixture
    def searcher(self):
        return AuthorsReprojectionSearcher(AuthorsReprojectionSearchConfig(search_scale=0.5))
