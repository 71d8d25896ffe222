"""The sanity-plot command draws a real keyframe (PNG with content)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np

from topomask.gt.plot import main


def test_plot_writes_a_keyframe_figure(shared_data, tmp_path: Path) -> None:
    out = tmp_path / "frame.png"
    main(["--logs", str(shared_data[0]), "--openlane-dict", str(shared_data[1]),
          "--log", "7fab2350-7eaf-3b7e-a39d-6937a4c1bede", "--out", str(out)])
    image = mpimg.imread(out)
    assert image.shape[0] > 500 and image.shape[1] > 500
    assert np.unique(image.reshape(-1, image.shape[-1]), axis=0).shape[0] > 20  # lines in several colours
