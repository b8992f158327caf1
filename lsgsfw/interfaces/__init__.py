"""Abstract interfaces of the five stages, and the dataset container; plugins implement them."""

from .dataset import Dataset
from .refiner import Refiner
from .relpose import RelPose
from .renderer import Renderer
from .retriever import Retriever
from .searcher import Searcher

#: kind name (as used in configs and the registry) -> interface class
INTERFACES = {
    "renderer": Renderer,
    "retriever": Retriever,
    "relpose": RelPose,
    "searcher": Searcher,
    "refiner": Refiner,
    "dataset": Dataset,
}

__all__ = ["Dataset", "Refiner", "RelPose", "Renderer", "Retriever", "Searcher", "INTERFACES"]
