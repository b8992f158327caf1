"""lsgsfw.devices: pipeline.device and the renderers' supported devices."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.devices import check_renderer_device, pipeline_device
from lsgsfw.errors import ConfigError
from lsgsfw.testing import MockRenderer


class TestPipelineDevice:
    def test_cpu(self):
        assert pipeline_device("cpu") == torch.device("cpu")

    def test_an_unknown_device_names_the_valid_ones(self):
        with pytest.raises(ConfigError, match="pipeline.device=tpu: not a valid value; valid: cpu, cuda"):
            pipeline_device("tpu")

    @pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")
    def test_cuda_without_cuda_is_one_line(self):
        with pytest.raises(ConfigError, match="CUDA is not available on this machine") as info:
            pipeline_device("cuda")
        assert "\n" not in str(info.value) and torch.__version__ in str(info.value)

    def test_cuda_when_available(self, monkeypatch):
        monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
        assert pipeline_device("cuda") == torch.device("cuda")


class TestCheckRendererDevice:
    def test_renderers_run_on_the_cpu_by_default(self):
        check_renderer_device(MockRenderer(), "mock", torch.device("cpu"))

    def test_a_cpu_only_renderer_is_refused_on_cuda(self):
        with pytest.raises(ConfigError, match="renderer=mock runs on cpu only"):
            check_renderer_device(MockRenderer(), "mock", torch.device("cuda"))

    def test_a_renderer_that_declares_cuda_passes(self):
        class CudaRenderer(MockRenderer):
            supported_devices = ("cpu", "cuda")

        check_renderer_device(CudaRenderer(), "cuda_mock", torch.device("cuda"))
