"""manicast.device: one parser and resolver of device names for training, the planner and the CLI."""

import argparse

import pytest
import torch

from manicast.cli import check_device
from manicast.device import DeviceError, DeviceSpec, parse_device, resolve_device
from manicast.forecast.training import TrainConfig
from manicast.planner.config import MPPIConfig
from manicast.planner.mppi import MPPI


@pytest.mark.parametrize(
    ("text", "kind", "index"),
    [
        ("auto", "auto", None),
        ("cpu", "cpu", None),
        (" CPU ", "cpu", None),
        ("cuda", "cuda", None),
        ("cuda:0", "cuda", 0),
        ("cuda:12", "cuda", 12),
        (None, "auto", None),
    ],
)
def test_parse_accepts_the_documented_names(text, kind, index):
    spec = parse_device(text)
    assert (spec.kind, spec.index) == (kind, index)
    assert parse_device(str(spec)) == spec


@pytest.mark.parametrize("text", ["gpu", "cuda:", "cuda:x", "cuda:-1", "cpu:0", "auto:1", "", "mps"])
def test_parse_refuses_other_names_naming_field_and_value(text):
    with pytest.raises(
        DeviceError, match=rf"TrainConfig\.device: expected auto, cpu, cuda or cuda:N \(got '{text}'\)"
    ):
        parse_device(text, "TrainConfig.device")


def test_spec_checks_its_fields():
    with pytest.raises(DeviceError, match="kind"):
        DeviceSpec("tpu")
    with pytest.raises(DeviceError, match="index"):
        DeviceSpec("cpu", 0)


def test_resolve_auto_follows_cuda_availability():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto").type == expected
    assert resolve_device(None).type == expected
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")
def test_cuda_refused_where_there_is_none():
    with pytest.raises(DeviceError, match="--device: 'cuda:1': no CUDA device is available here"):
        parse_device("cuda:1").check_available("--device")
    with pytest.raises(argparse.ArgumentTypeError, match="no CUDA device"):
        check_device("cuda")


def test_cli_check_device_returns_the_canonical_spelling():
    assert check_device(" Auto") == "auto"
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected auto, cpu, cuda or cuda:N \(got 'gpu'\)"):
        check_device("gpu")


def test_training_and_planner_use_the_same_parser():
    assert TrainConfig(device=" CPU").device == "cpu"
    with pytest.raises(DeviceError, match="TrainConfig.device: expected"):
        TrainConfig(device="gpu")
    mppi_args = (torch.zeros(2) - 1, torch.ones(2), lambda *a: None)
    assert MPPI(MPPIConfig(), *mppi_args, device="cpu").device == torch.device("cpu")
    with pytest.raises(DeviceError, match="got 'gpu'"):
        MPPI(MPPIConfig(), *mppi_args, device="gpu")
