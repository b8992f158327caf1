"""``lsgsfw fit``: a 3DGS trainer that renders through the Renderer interface (runs on a CPU).

Modules, one job each: :mod:`.config` (schema), :mod:`.params` (raw trainable tensors),
:mod:`.init` (first Gaussians), :mod:`.losses`, :mod:`.optim` (Adam + schedules),
:mod:`.densify_mcmc` / :mod:`.densify_adc` (densification), :mod:`.exposure`,
:mod:`.checkpoint`, :mod:`.trainer` (the loop), :mod:`.evaluate`, :mod:`.plots`, :mod:`.run`
(the command).
"""

from __future__ import annotations

from .config import FitAppConfig, FitOptions, store_fit_configs

__all__ = ["FitAppConfig", "FitOptions", "store_fit_configs"]
