"""``limit_compute_threads`` caps both pools a process computes with (torch's and OpenCV's)."""

from __future__ import annotations

import importlib

import cv2
import pytest
import torch

from common.compute_threads import limit_compute_threads


def test_both_pools_are_limited_and_at_least_one_thread_is_kept():
    before = (torch.get_num_threads(), cv2.getNumThreads())
    try:
        cv2.setNumThreads(2)
        limit_compute_threads(1)
        assert (torch.get_num_threads(), cv2.getNumThreads()) == (1, 1)
        limit_compute_threads(0)  # never below one thread
        assert (torch.get_num_threads(), cv2.getNumThreads()) == (1, 1)
    finally:
        torch.set_num_threads(before[0])
        cv2.setNumThreads(before[1])


@pytest.mark.parametrize("main", ["services.actor.__main__", "services.learner.__main__"])
@pytest.mark.parametrize("bad", ["0", "-2", "two"])
def test_a_service_refuses_a_thread_count_below_one_by_name(main, bad, capsys):
    module = importlib.import_module(main)
    with pytest.raises(SystemExit) as e:
        module.main(["--threads", bad])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--threads" in err and repr(bad) in err


def test_the_evaluator_refuses_a_thread_count_below_one_by_name(capsys):
    from services.evaluator.__main__ import serve

    with pytest.raises(SystemExit) as e:
        serve(["--threads", "0"])
    assert e.value.code == 2
    assert "--threads" in capsys.readouterr().err
