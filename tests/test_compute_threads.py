"""``limit_compute_threads`` caps both pools a process computes with (torch's and OpenCV's)."""

from __future__ import annotations

import cv2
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
