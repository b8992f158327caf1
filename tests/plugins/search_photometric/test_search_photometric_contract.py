"""The photometric searcher (both variants) against the Searcher contract suite."""

import pytest

from lsgsfw.testing.contracts.searcher import SearcherContractSuite
from lsgsfw_plugins.search_photometric.config import PhotometricSearchConfig
from lsgsfw_plugins.search_photometric.searcher import PhotometricSearcher


class TestPaperVariantContract(SearcherContractSuite):
    @pytest.fixture
    def searcher(self):
        return PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5))


class TestAuthorsVariantContract(SearcherContractSuite):
    @pytest.fixture
    def searcher(self):
        return PhotometricSearcher(PhotometricSearchConfig(variant="authors", search_scale=0.5))
