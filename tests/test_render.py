import numpy as np

from hoijax.assets.scene import build_model
from hoijax.viz.render import render_frames, save_strip


def test_render_strip_shows_the_humanoid(tmp_path):
    m = build_model(None)
    q = np.zeros((2, m.nq))
    q[:, 2], q[:, 3] = 0.94, 1.0
    q[1, 0] = 0.3
    imgs = render_frames(m, q, size=(96, 128))
    assert imgs.shape == (2, 128, 96, 3)
    centre = imgs[0, 30:100, 35:60].astype(float)
    border = imgs[0, 30:100, :10].astype(float)
    assert abs(centre.mean() - border.mean()) > 10  # the body is drawn, not just floor and sky
    save_strip(imgs, str(tmp_path / "s.png"))
    assert (tmp_path / "s.png").stat().st_size > 1000
