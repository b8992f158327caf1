"""The AnyLoc retriever passes the Retriever contract suite (dense_sift, with and without DB Aug.)."""

import pytest
from omegaconf import OmegaConf

from lsgsfw.testing.contracts.retriever import RetrieverContractSuite
from lsgsfw_plugins.retrieval_anyloc.config import AnyLocRetrieverConfig
from lsgsfw_plugins.retrieval_anyloc.retriever import AnyLocRetriever


def make_retriever(**overrides):
    cfg = OmegaConf.merge(OmegaConf.structured(AnyLocRetrieverConfig), overrides)
    # small settings keep the suite fast: 8 clusters, descriptors at 160 px
    return AnyLocRetriever(cfg)


class TestAnyLocDenseSiftAugmented(RetrieverContractSuite):
    @pytest.fixture
    def retriever(self):
        return make_retriever(num_clusters=8, image_size=160, db_augmentation=True)


class TestAnyLocDenseSiftRealOnly(RetrieverContractSuite):
    @pytest.fixture
    def retriever(self):
        return make_retriever(num_clusters=8, image_size=160, db_augmentation=False)


class TestAnyLocGeM(RetrieverContractSuite):
    @pytest.fixture
    def retriever(self):
        return make_retriever(aggregation="gem", image_size=160, db_augmentation=False)
