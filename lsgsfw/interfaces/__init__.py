"""Abstract interfaces of the five stages; plugins implement them."""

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
}

__all__ = ["Refiner", "RelPose", "Renderer", "Retriever", "Searcher", "INTERFACES"]
