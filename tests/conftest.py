import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def paper():
    from dobc_mj.model.structure import paper_building

    return paper_building()


@pytest.fixture(scope="session")
def elcentro():
    from dobc_mj.model.ground_motion import load_record

    return load_record("elcentro")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def figure_fits():
    """``check(fig, name)``: drawn, every label, title and note of ``fig`` lies inside its canvas and no two
    panels (axes with their labels; insets and colorbars aside) or figure texts (notes, suptitle) overlap."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    def check(fig, name=""):
        renderer = FigureCanvasAgg(fig).get_renderer()
        fig.draw(renderer)
        box = fig.bbox
        outer = fig.get_tightbbox(renderer).transformed(fig.dpi_scale_trans)  # inches → display units
        assert box.x0 - 1 <= outer.x0 and outer.x1 <= box.x1 + 1 and box.y0 - 1 <= outer.y0 and outer.y1 <= box.y1 + 1, name
        panels = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_label() != "<colorbar>"
                  and not any(ax in other.child_axes for other in fig.axes)]  # fmt: skip
        panels += [t.get_window_extent(renderer) for t in fig.texts if t.get_text()]  # notes, the suptitle
        for i, a in enumerate(panels):
            for b in panels[i + 1 :]:
                assert not a.overlaps(b), name

    return check
